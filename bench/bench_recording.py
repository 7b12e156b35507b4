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
Benchmark of MCAP recording in the node: CPU and physics lateness with recording off and on.

The node (sim mode, 1 kHz physics, 50 Hz publishing of every topic, driven by 50 Hz
``cmd_vel``) runs in a child process together with a thread that hands 2,000 python-can
frames/s to the recorder's frame tap, the way a CAN drive's bus thread does. Off and on
alternate in the same run (off, on, off, on: the machine's load drifts); the frame thread
runs in both, so the difference is what recording costs:

* CPU share of one core of the node process (``/proc/<pid>/stat``), on minus off, target
  <= 5 %;
* physics-loop lateness p99 with recording on and off (target: unchanged within noise, i.e.
  no worse than the worst window without recording plus 0.5 ms).

    python bench/bench_recording.py [--duration 15]
"""

import argparse
from pathlib import Path
import statistics
import sys
import tempfile
import threading
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO  # noqa: E402 - sets the environment first
from bench_node import measure  # noqa: E402 - after the environment

FRAME_RATE = 2000.0             # [frames/s] raw CAN handed to the frame tap


def child(recording: str, directory: str) -> None:
    """Run the node with recording on or off and a 2,000 frames/s frame-tap thread."""
    import can
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.parameter import Parameter
    from ddmr_twin.twin_node import TwinNode
    rclpy.init(args=['twin_node', '--ros-args', '--params-file',
                     str(REPO / 'config' / 'archie_junior.yaml')])
    node = TwinNode(parameter_overrides=[
        Parameter('log.enabled', value=recording == 'on'),
        Parameter('log.directory', value=directory)])
    recorder = node.recorder
    running = True

    def frames():
        period = 1.0 / FRAME_RATE
        next_time = time.monotonic()
        count = 0
        while running:
            next_time += 10 * period         # 10 frames per 5 ms wake-up, as a busy bus
            delay = next_time - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            for _ in range(10):
                count += 1
                recorder._on_frame('rx', can.Message(
                    timestamp=time.time(), arbitration_id=0x009 + (count % 4) * 0x20,
                    data=count.to_bytes(8, 'little'), is_extended_id=False))
    try:
        node.trigger_configure()
        # the frame topic as a CAN drive's configure selects it (sim has no frame tap)
        recorder._selected['~/can/rx'] = (node.resolve_topic_name('~/can/rx'),
                                          'can_msgs/msg/Frame')
        node.trigger_activate()
        threading.Thread(target=frames, daemon=True).start()
        if node.drive is not None:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        running = False
        node.destroy_node()
        rclpy.try_shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--duration', type=float, default=15.0, help='window per run [s]')
    parser.add_argument('--child', nargs=2, metavar=('ON_OFF', 'DIR'), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(*args.child)
        return 0
    results = {'off': [], 'on': []}
    with tempfile.TemporaryDirectory(prefix='ddmr_twin_bench_bags_') as directory:
        for mode in ('off', 'on', 'off', 'on'):
            print(f'recording {mode}: node + {FRAME_RATE:.0f} frames/s, {args.duration:g} s ...',
                  flush=True)
            result = measure([sys.executable, __file__, '--child', mode, directory],
                             args.duration, drive=True)
            results[mode].append(result)
        bags = list(Path(directory).glob('*/*.mcap'))
        size = sum(p.stat().st_size for p in bags)
        from ddmr_twin.recording.reading import scan_file
        messages = sum(scan_file(p).message_count for p in bags)
    cpu = {m: statistics.mean(r['cpu'] for r in results[m]) for m in results}
    p99 = {m: [1e3 * float(r['loop'].get('lateness_p99_total', 'nan')) for r in results[m]]
           for m in results}
    added = cpu['on'] - cpu['off']
    print(f'CPU of one core: off {100 * cpu["off"]:.1f} %, on {100 * cpu["on"]:.1f} %, added '
          f'{100 * added:.1f} % (target <= 5 %), ratio on/off {cpu["on"] / cpu["off"]:.2f}')
    print(f'physics lateness p99: off {", ".join(f"{v:.3f}" for v in p99["off"])} ms, on '
          f'{", ".join(f"{v:.3f}" for v in p99["on"])} ms')
    per_second = messages / (2 * args.duration)
    print(f'recorded {messages} messages ({per_second:.0f}/s over the on windows and '
          f'start-up), {size / 1e6:.1f} MB zstd')
    # lateness: 'unchanged within noise' = no worse than the worst off window plus 0.5 ms
    # (on a shared machine the p99 swings by milliseconds between windows either way)
    same = max(p99['on']) <= max(p99['off']) + 0.5
    print(f'lateness p99 on within the noise of off: {"yes" if same else "NO"}')
    ok = added <= 0.05 and same
    print('targets met' if ok else 'targets NOT met')
    return 0


if __name__ == '__main__':
    sys.exit(main())
