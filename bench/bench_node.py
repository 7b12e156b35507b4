# Copyright 2026 ddmr_twin developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Benchmark of the twin node: sim mode, 1 kHz physics, 50 Hz publishing of every topic.

Starts ``python -m ddmr_twin node --ros-args --params-file config/archie_junior.yaml`` as a
subprocess, drives it with 50 Hz TwistStamped commands (changing every 0.5 s), and reports:

* CPU share of one core of the node process (``/proc/<pid>/stat`` utime + stime over the
  measured window, after start-up), target <= 15 %;
* physics-loop lateness p50 / p99 (actual minus scheduled tick start), target p99 <= 2 ms;
* cmd_vel-to-wheel-set-point latency p50 / p99 (command stamp to the physics tick applying
  the set-point derived from it);

and the CPU share of a baseline measured in the same run: an idle rclpy node shaped like the
twin (1 Hz timer, a cmd_vel subscription receiving the same commands, and sleeping threads
at 500 Hz, 100 Hz and 50 Hz), doing nothing.

    python bench/bench_node.py [--duration 60]
"""

import argparse
import math
import subprocess
import sys
import threading
import time

from _common import cpu_seconds, REPO, send_commands, stop_node_process   # sets the environment


def baseline_child() -> None:
    """
    Run an idle rclpy node shaped like the twin, doing nothing.

    Its 1 Hz timer (diagnostics), a cmd_vel subscription, and sleeping threads at the
    twin's wake-up rates: 500 Hz physics (two 1 ms ticks per wake-up), 100 Hz command gate,
    50 Hz publishing.
    """
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from rclpy.executors import ExternalShutdownException
    rclpy.init()
    node = rclpy.create_node('ddmr_twin_baseline')
    node.create_timer(1.0, lambda: None)
    node.create_subscription(TwistStamped, 'cmd_vel', lambda message: None, 10)
    running = True

    def loop(period_ns):
        next_ns = time.monotonic_ns()
        while running:
            next_ns += period_ns
            delay = next_ns - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay * 1e-9)
    for period_ns in (2_000_000, 10_000_000, 20_000_000):
        threading.Thread(target=loop, args=(period_ns,), daemon=True).start()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        running = False
        node.destroy_node()
        rclpy.try_shutdown()


def measure(command: list, duration: float, drive: bool) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from rclpy.executors import SingleThreadedExecutor
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    last = {}

    def on_diagnostics(message):
        for status in message.status:
            if status.name.endswith('loop timing'):
                last['loop'] = {kv.key: kv.value for kv in status.values}
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    publisher = node.create_publisher(TwistStamped, 'cmd_vel', 10)
    try:
        if drive:
            end = time.monotonic() + 90.0
            while 'loop' not in last and time.monotonic() < end and process.poll() is None:
                executor.spin_once(timeout_sec=0.1)
            if 'loop' not in last:
                raise RuntimeError('the node did not start: ' + (process.stderr.read() or ''))
        else:
            time.sleep(2.0)
        cpu0, wall0 = cpu_seconds(process.pid), time.monotonic()
        send_commands(node, executor, publisher, wall0, duration)   # the same for both
        cpu1, wall1 = cpu_seconds(process.pid), time.monotonic()
        if drive:
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
        return {'cpu': (cpu1 - cpu0) / (wall1 - wall0), 'loop': last.get('loop', {})}
    finally:
        stop_node_process(executor, node, context, process)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--duration', type=float, default=60.0, help='window [s]')
    parser.add_argument('--baseline-child', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.baseline_child:
        baseline_child()
        return 0
    node_command = [sys.executable, '-m', 'ddmr_twin', 'node', '--ros-args', '--params-file',
                    str(REPO / 'config' / 'archie_junior.yaml')]
    print(f'twin node, sim, 1 kHz physics, 50 Hz publishing, {args.duration:g} s ...',
          flush=True)
    twin = measure(node_command, args.duration, drive=True)
    print(f'baseline (idle rclpy node shaped like the twin), {args.duration:g} s ...',
          flush=True)
    base = measure([sys.executable, __file__, '--baseline-child'], args.duration, drive=False)
    loop = twin['loop']

    def ms(key):
        value = float(loop.get(key, 'nan'))
        return value * 1e3

    p99 = ms('lateness_p99_total')
    print(f'CPU of one core: node {100 * twin["cpu"]:.1f} %  (target <= 15 %), baseline '
          f'{100 * base["cpu"]:.1f} %, ratio {twin["cpu"] / max(base["cpu"], 1e-9):.1f}x')
    print(f'physics lateness: p50 {ms("lateness_p50_total"):.3f} ms, p99 {p99:.3f} ms '
          f'(target p99 <= 2 ms), overruns {loop.get("overruns_total")} of '
          f'{loop.get("ticks")} ticks')
    print(f'cmd_vel -> set-point latency: p50 {ms("cmd_to_setpoint_p50"):.3f} ms, p99 '
          f'{ms("cmd_to_setpoint_p99"):.3f} ms')
    ok = twin['cpu'] <= 0.15 and (not math.isnan(p99) and p99 <= 2.0)
    print('targets met' if ok else 'targets NOT met')
    return 0


if __name__ == '__main__':
    sys.exit(main())
