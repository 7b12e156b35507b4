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
Benchmark of hardware mode: feedback decoding rate, CPU share, cmd_vel-to-frame latency.

In a private network namespace (``tools/in-private-netns python bench/bench_can.py``) the
robot is ``python -m ddmr_twin can-emulator`` in its own process on ``udp_multicast``,
sending encoder estimates and Iq at 1 kHz per motor (4,000 feedback frames/s, plus the
heartbeats), and the twin node runs in hardware mode as a subprocess, driven by 50 Hz
``TwistStamped`` commands from this script (a slow ramp of linear.x, each command a little
faster than the last). Reported:

* feedback frames decoded per second by the node and lost frames (the emulator's count per
  id against the node's data frames, from a first quiet bus once the node is armed, so
  frames sent before the node opened its bus do not count, to the end), target >= 4,000/s
  without loss;
* CPU share of one core of the node process over the window, target <= 25 %, and of each of
  its threads (OS thread names: ``ddmr_twin_can_r`` is the CAN reader);
* cmd_vel-to-command-frame latency p50 / p99 on the wire, target p99 <= one control period
  (10 ms): for each command of the CPU window, its stamp to the bus receive time of the
  first Set_Input_Vel frame of the left motor that carries it (each command's value is its
  own, and its first set-point is the command itself: the ramp is far inside the limits).
  The node applies a new command at once (``apply_cmd_vel_on_arrival``), so this is the
  DDS delivery, the node's handling and the bus. The node's own figure (stamp to its send
  call, whole run, start-up included) is printed too;

against a baseline measured in the same run: a bare python-can receiver process on the
same bus (``bus.recv`` in a loop, counting), i.e. what python-can itself costs per frame;
it runs from before the node starts to the end (mute phases included) and logs the
Set_Input_Vel frames for the latency.

Outside a private namespace udp_multicast is not used (its frames could leave the
machine): the emulator and a CanDrive then share one process on the ``virtual`` bus, and
the CPU figures are those of the drive's reader thread, against a bare ``recv`` thread.

    python bench/bench_can.py [--duration 20]
"""

import argparse
import json
import math
import os
import subprocess
import sys
import threading
import time

from _common import cpu_seconds, REPO, thread_seconds   # sets the environment
import numpy

FEEDBACK_IDS = ('0x9', '0x14', '0x29', '0x34')     # encoder and Iq of nodes 0 and 1
RATE = 1000.0                   # [Hz] per motor and frame type
COMMAND_RATE = 50.0             # [Hz] cmd_vel
COMMAND_START = 0.1             # [m/s] the first command's linear.x ...
COMMAND_STEP = 1e-5             # [m/s] ... and each next one's increase: a ramp of 0.5 mm/s^2,
# far inside the limits, so each command's first set-point is the command itself and tells
# the frames apart (about 1.6e-4 rev/s per step at the motor, float32 resolves 2e-7)
SET_INPUT_VEL_LEFT = 0x0D       # node 0 (left), Set_Input_Vel


def bare_receiver(group: str) -> None:
    """
    Child: count the feedback frames on the bus until SIGTERM, and log the set-points.

    Prints the count and the seconds it ran, then a JSON list of node 0's Set_Input_Vel
    frames as [receive time [s], velocity [rev/s]] (the kernel's receive timestamps).
    """
    import signal
    import struct
    import can
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    bus = can.Bus(interface='udp_multicast', channel=group, ignore_config=True)
    feedback = {int(k, 16) for k in FEEDBACK_IDS}
    count = 0
    setpoints = []
    start = time.monotonic()
    while not stop:
        message = bus.recv(0.05)
        if message is None:
            continue
        if message.arbitration_id in feedback:
            count += 1
        elif message.arbitration_id == SET_INPUT_VEL_LEFT and len(message.data) == 8:
            setpoints.append((message.timestamp, struct.unpack_from('<f', message.data)[0]))
    elapsed = time.monotonic() - start
    bus.shutdown()
    print(count, elapsed)
    print(json.dumps(setpoints))


def values_of(status) -> dict:
    return {v.key: v.value for v in status.values}


def feedback_sum(counts: dict) -> int:
    return sum(counts.get(k, 0) for k in FEEDBACK_IDS)


def by_id(text: str) -> dict:
    return {k: int(v) for k, v in (item.split(':') for item in text.split())}


def netns_run(duration: float) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    group = f'239.74.{os.getpid() % 250}.200'
    env = dict(os.environ)
    emulator = subprocess.Popen(
        [sys.executable, '-m', 'ddmr_twin', 'can-emulator', '--robot', 'nico_bot',
         '--interface', 'udp_multicast', '--channel', group, '--encoder-rate', str(RATE),
         '--iq-rate', str(RATE), '--watchdog-timeout', '2'], cwd=REPO, env=env,
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert json.loads(emulator.stdout.readline())['ready']
    # the baseline runs from before the node starts to the end: its start-up (a Python
    # process importing python-can) does not land in the node's measured window
    baseline = subprocess.Popen([sys.executable, __file__, '--bare-receiver', group],
                                env=env, stdout=subprocess.PIPE, text=True)
    node = subprocess.Popen(
        [sys.executable, '-m', 'ddmr_twin', 'node', '--ros-args', '--params-file',
         str(REPO / 'config' / 'nico_bot.yaml'), '-p', 'mode:=hardware',
         '-p', 'can.interface:=udp_multicast', '-p', f'can.channel:={group}',
         # the loss count mutes the feedback once: the automatic policy resumes after it
         # (the default latches until ~/clear_faults)
         '-p', 'can.fault_recovery:=auto', '-p', 'enable_odom_tf:=false'], cwd=REPO, env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True)
    rclpy.init()
    client = rclpy.create_node('bench_can_driver')
    publisher = client.create_publisher(TwistStamped, 'cmd_vel', 10)
    last = {}
    fresh = {}                  # statuses arrived since the caller last cleared it

    def on_diagnostics(message):
        for status in message.status:
            last[status.name.split(': ', 1)[-1]] = status
            fresh[status.name.split(': ', 1)[-1]] = status

    client.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)

    # the driver: commands from a thread of their own at 50 Hz, the executor spinning in
    # another (blocking, woken only by /diagnostics), so this process stays light
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor()
    executor.add_node(client)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    driving = threading.Event()
    driving.set()

    commands = []               # (stamp [s], linear.x [m/s]) of every command sent

    def drive_commands():
        next_send = time.monotonic()
        while driving.is_set():
            message = TwistStamped()
            now = time.time_ns()
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(now, 10 ** 9)
            message.twist.linear.x = COMMAND_START + COMMAND_STEP * len(commands)
            publisher.publish(message)
            commands.append((now * 1e-9, message.twist.linear.x))
            next_send += 1.0 / COMMAND_RATE
            time.sleep(max(next_send - time.monotonic(), 0.0))

    threading.Thread(target=drive_commands, daemon=True).start()

    def spin(seconds):
        time.sleep(seconds)

    def ask(command):
        emulator.stdin.write(command + '\n')
        emulator.stdin.flush()
        return json.loads(emulator.stdout.readline())

    def wait_armed():
        start = time.monotonic()
        while any(side not in last or last[side].level != b'\x00'
                  for side in ('left motor', 'right motor')):
            spin(0.2)
            if time.monotonic() - start > 60 or node.poll() is not None:
                raise SystemExit(f'the node did not come up: {node.stderr.read()}')

    def quiet_counts(seconds):
        """Mute the feedback; return (sent, received) per id once both sides are settled."""
        emulator.stdin.write(f'mute both {seconds}\n')
        emulator.stdin.flush()
        spin(0.3)                       # frames in flight reach the node
        sent = ask('truth')['sent_by_id']
        fresh.clear()                   # a CAN bus status from now on: the quiet bus
        end = time.monotonic() + seconds
        while 'CAN bus' not in fresh and time.monotonic() < end:
            spin(0.05)
        return sent, by_id(values_of(fresh['CAN bus'])['rx_by_id'])

    try:
        wait_armed()
        # loss is counted from here: the emulator sends from its start, before the node
        # (a second later) has opened the bus; a mute longer than a diagnostics period
        # gives one count of both sides with nothing in flight (the node faults on the
        # missing feedback and recovers)
        sent_before, received_before = quiet_counts(2.5)
        wait_armed()
        spin(2.0)                                       # warm-up
        cpu0, wall0, base0 = cpu_seconds(node.pid), time.monotonic(), cpu_seconds(baseline.pid)
        wall_clock0 = time.time()
        threads0 = thread_seconds(node.pid)
        window_sent0 = feedback_sum(ask('truth')['sent_by_id'])
        spin(duration - 1.0)
        cpu1, wall1, base1 = cpu_seconds(node.pid), time.monotonic(), cpu_seconds(baseline.pid)
        wall_clock1 = time.time()
        threads1 = thread_seconds(node.pid)
        window_sent1 = feedback_sum(ask('truth')['sent_by_id'])
        baseline.terminate()
        counts_line, setpoints_line = baseline.communicate(timeout=30)[0].splitlines()[:2]
        bare_frames, bare_seconds = (float(value) for value in counts_line.split())
        window_commands = [c for c in commands if wall_clock0 <= c[0] <= wall_clock1]
        emulator.stdin.write(f'mute both {duration + 30}\n')    # stop feedback: let the
        emulator.stdin.flush()                                  # counts settle
        spin(2.5)
        sent = ask('truth')['sent_by_id']
        received = by_id(values_of(last['CAN bus'])['rx_by_id'])
        loop = values_of(last['loop timing'])
        sent = {k: n - sent_before.get(k, 0) for k, n in sent.items()}
        received = {k: n - received_before.get(k, 0) for k, n in received.items()}
    finally:
        driving.clear()
        if baseline.poll() is None:
            baseline.kill()
        node.terminate()
        node.wait(timeout=20)
        emulator.stdin.write('quit\n')
        emulator.stdin.flush()
        emulator.wait(timeout=20)
        executor.shutdown(timeout_sec=1.0)
        spinner.join(timeout=2.0)
        client.destroy_node()
        rclpy.try_shutdown()
    window = wall1 - wall0
    sent_feedback = feedback_sum(sent)
    got_feedback = feedback_sum(received)
    node_cpu = (cpu1 - cpu0) / window
    base_cpu = (base1 - base0) / window
    print(f'feedback: emulator sent {sent_feedback} encoder+Iq frames, '
          f'{(window_sent1 - window_sent0) / window:.0f}/s in the CPU window (nominal '
          f'{4 * RATE:.0f}/s); the node decoded {got_feedback}, lost '
          f'{sent_feedback - got_feedback} ({100 * (1 - got_feedback / sent_feedback):.1f} %); '
          f'the bare receiver counted {bare_frames / bare_seconds:.0f}/s over its '
          f'{bare_seconds:.0f} s, mute phases included '
          '(target >= 4000/s, no loss)')
    print(f'CPU of one core: node process {100 * node_cpu:.1f} % (target <= 25 %), bare '
          f'python-can receiver {100 * base_cpu:.1f} %, ratio '
          f'{node_cpu / max(base_cpu, 1e-9):.2f}x')
    shares = sorted(((threads1[name] - threads0.get(name, 0.0)) / window, name)
                    for name in threads1)
    print('  by thread: ' + ', '.join(f'{name} {100 * share:.1f} %' for share, name in
                                      reversed(shares) if share >= 0.002))
    latencies, unmatched = wire_latencies(window_commands, json.loads(setpoints_line))
    p50, p99 = (float(numpy.percentile(latencies, q)) for q in (50, 99))
    print(f'cmd_vel -> Set_Input_Vel frame on the bus, {len(latencies)} commands of the CPU '
          f'window: p50 {1e3 * p50:.2f} ms, p99 {1e3 * p99:.2f} ms = {p99 / 0.01:.2f} control '
          f'periods (target <= 1), max {1e3 * max(latencies):.1f} ms; {unmatched} without a '
          'frame')
    print(f"  the node's own figure (cmd_vel stamp to its send call, whole run, start-up "
          f'included): p50 {1e3 * float(loop["cmd_to_setpoint_p50"]):.2f} ms, p99 '
          f'{1e3 * float(loop["cmd_to_setpoint_p99"]):.2f} ms')


def wire_latencies(commands: list, setpoints: list) -> tuple:
    """
    Match each command to the first Set_Input_Vel frame that carries it; return latencies.

    ``commands``: (stamp [s], linear.x [m/s]); ``setpoints``: (bus time [s], rev/s) of the
    left motor. The frame value is linear.x / r G / (2 pi) (angular.z = 0, direction +1);
    a frame matches when it is within a third of a command step of that.
    """
    from ddmr_twin.config import load_robot
    robot = load_robot('nico_bot')
    scale = robot.motor.gear_ratio / (2.0 * math.pi * robot.drive_wheels.radius)
    tolerance = COMMAND_STEP * scale / 3.0
    times = numpy.array([t for t, _ in setpoints])
    values = numpy.array([v for _, v in setpoints])
    latencies, unmatched = [], 0
    for stamp, linear in commands:
        match = numpy.nonzero((times >= stamp) & (numpy.abs(values - linear * scale)
                                                  < tolerance))[0]
        if len(match):
            latencies.append(times[match[0]] - stamp)
        else:
            unmatched += 1
    return latencies, unmatched


def virtual_run(duration: float) -> None:
    import can
    from ddmr_twin.config import load_robot
    from ddmr_twin.drive.can.emulator import CanEmulator
    from ddmr_twin.drive.can.settings import CanSettings
    from ddmr_twin.drive.hardware import CanDrive
    print('not in a private network namespace: emulator and drive share one process on '
          "python-can's virtual bus (run under tools/in-private-netns for udp_multicast and "
          'the node process)')
    robot = load_robot('nico_bot')
    settings = CanSettings(interface='virtual', channel='bench_can')
    emulator = CanEmulator(robot, 'virtual', 'bench_can', settings, encoder_rate=RATE,
                           iq_rate=RATE, watchdog_timeout=2.0)
    emulator.start()
    drive = CanDrive(robot, settings)
    drive.open()
    drive.start()
    bare = can.Bus(interface='virtual', channel='bench_can', ignore_config=True)
    bare_count = [0, True]

    def bare_loop():
        bare_count.append(threading.get_native_id())
        while bare_count[1]:
            if bare.recv(0.05) is not None:
                bare_count[0] += 1

    thread = threading.Thread(target=bare_loop, daemon=True)
    thread.start()
    time.sleep(1.0)
    reader = drive.transport._thread.native_id
    pid = os.getpid()
    c0, b0, w0 = cpu_seconds(pid, reader), cpu_seconds(pid, bare_count[2]), time.monotonic()
    end = time.monotonic() + duration
    while time.monotonic() < end:
        drive.set_wheel_velocities(2.0, 2.0, time.time_ns())
        time.sleep(0.01)
    c1, b1, w1 = cpu_seconds(pid, reader), cpu_seconds(pid, bare_count[2]), time.monotonic()
    emulator.mute(None, 60.0)
    time.sleep(0.5)
    sent = sum(emulator.sent_by_id[int(k, 16)] for k in FEEDBACK_IDS)
    got = sum(drive.transport.rx_counts[int(k, 16)] for k in FEEDBACK_IDS)
    bare_count[1] = False
    drive.close()
    emulator.stop()
    bare.shutdown()
    window = w1 - w0
    print(f'feedback: sent {sent}, decoded {got}, lost {sent - got}; reader thread '
          f'{100 * (c1 - c0) / window:.1f} % of a core, bare recv thread '
          f'{100 * (b1 - b0) / window:.1f} %, ratio {(c1 - c0) / max(b1 - b0, 1e-9):.2f}x')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--duration', type=float, default=20.0, help='window [s]')
    parser.add_argument('--bare-receiver', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.bare_receiver:
        bare_receiver(args.bare_receiver)
        return 0
    if os.environ.get('DDMR_TWIN_NETNS') == '1':
        netns_run(args.duration)
    else:
        virtual_run(args.duration)
    return 0


if __name__ == '__main__':
    sys.exit(main())
