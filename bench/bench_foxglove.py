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
Benchmark of live force monitoring: the Foxglove server and the force markers.

The twin node (sim, Archie Junior, 1 kHz physics, 50 Hz publishing, driven by 50 Hz
TwistStamped commands) runs as a subprocess in four configurations, interleaved round by
round so that the load of the machine hits them alike:

* ``base``: foxglove.enabled false, markers on (the default node);
* ``foxglove``: the server on, one WebSocket client (foxglove.sdk.v1) subscribed to every
  channel and reading;
* ``stalled``: the server on, one client subscribed to every channel that never reads
  (4 KiB receive window);
* ``no markers``: foxglove off, markers.enabled false.

It prints each configuration's CPU share of one core (``/proc`` utime + stime of the node
process: the SDK's server threads included), of its publishing thread, and the physics
lateness p99 of the diagnostics windows (median and worst window), then the differences to
``base``. Targets: server + client <= 3 % of one core, lateness p99 unchanged within noise;
markers <= 1 %.

    python bench/bench_foxglove.py [--duration 20] [--rounds 2]
"""

import argparse
import json
import re
import socket
import statistics
import subprocess
import sys
import threading
import time

# sets the environment
from _common import cpu_seconds, REPO, send_commands, stop_node_process, thread_seconds

CONFIGS = {
    'base': [],
    'foxglove': ['-p', 'foxglove.enabled:=true', '-p', 'foxglove.port:=0'],
    'stalled': ['-p', 'foxglove.enabled:=true', '-p', 'foxglove.port:=0'],
    'no markers': ['-p', 'markers.enabled:=false'],
}


def _client(port: int, reading: bool):
    """Connect, subscribe to every channel; read in a thread unless stalled."""
    from websockets.sync.client import connect
    sock = socket.socket()
    if not reading:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(('127.0.0.1', port))
    ws = connect(f'ws://127.0.0.1:{port}', sock=sock, subprotocols=['foxglove.sdk.v1'],
                 max_queue=1 if not reading else 1024).__enter__()    # closed by measure()
    json.loads(ws.recv(timeout=10))
    channels = []
    while not channels:
        frame = ws.recv(timeout=10)
        message = json.loads(frame) if isinstance(frame, str) else {'op': 'time'}
        if message['op'] == 'advertise':
            channels = message['channels']
    ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
        {'id': c['id'], 'channelId': c['id']} for c in channels]}))
    counts = {'messages': 0, 'bytes': 0}
    if reading:
        def read():
            try:
                for frame in ws:
                    counts['messages'] += 1
                    counts['bytes'] += len(frame)
            except Exception:  # noqa: B902 - the connection closes at the end
                pass
        threading.Thread(target=read, daemon=True).start()
    return ws, counts


def measure(name: str, duration: float) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from rclpy.executors import SingleThreadedExecutor
    command = [sys.executable, '-m', 'ddmr_twin', 'node', '--ros-args', '--params-file',
               str(REPO / 'config' / 'archie_junior.yaml'), *CONFIGS[name]]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    lines: list = []
    threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True).start()
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    windows: list = []
    ws = None
    counts = {}

    def on_diagnostics(message):
        for status in message.status:
            if status.name.endswith('loop timing'):
                values = {kv.key: kv.value for kv in status.values}
                windows.append(float(values['lateness_p99']))
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    publisher = node.create_publisher(TwistStamped, 'cmd_vel', 10)
    try:
        end = time.monotonic() + 90.0
        while not windows and time.monotonic() < end and process.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        if not windows:
            raise RuntimeError('the node did not start: ' + ''.join(lines))
        if name in ('foxglove', 'stalled'):
            found = [re.search(r'Foxglove server: ws://127\.0\.0\.1:(\d+)', line)
                     for line in list(lines)]
            port = int(next(m for m in found if m).group(1))
            ws, counts = _client(port, reading=name == 'foxglove')
        start = time.monotonic()
        while time.monotonic() - start < 2.0:      # settle: the first windows are start-up
            executor.spin_once(timeout_sec=0.01)
        windows.clear()
        cpu0, wall0 = cpu_seconds(process.pid), time.monotonic()
        threads0 = thread_seconds(process.pid)
        send_commands(node, executor, publisher, wall0, duration)
        cpu1, wall1 = cpu_seconds(process.pid), time.monotonic()
        threads1 = thread_seconds(process.pid)
        publish = (threads1.get('ddmr_twin_publi', 0.0) - threads0.get('ddmr_twin_publi', 0.0))
        span = wall1 - wall0
        threads = {k: (v - threads0.get(k, 0.0)) / span for k, v in threads1.items()}
        return {'cpu': (cpu1 - cpu0) / span, 'publish': publish / span, 'threads': threads,
                'p99': list(windows), 'received': dict(counts)}
    finally:
        if ws is not None:
            ws.close()
        stop_node_process(executor, node, context, process)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--duration', type=float, default=20.0, help='window per run [s]')
    parser.add_argument('--rounds', type=int, default=2, help='rounds of all configurations')
    args = parser.parse_args()
    results = {name: [] for name in CONFIGS}
    for round_ in range(args.rounds):
        for name in CONFIGS:
            print(f'round {round_ + 1}/{args.rounds}: {name}, {args.duration:g} s ...',
                  flush=True)
            results[name].append(measure(name, args.duration))
    summary = {}
    for name, runs in results.items():
        windows = [p for run in runs for p in run['p99']]
        summary[name] = {
            'cpu': statistics.mean(r['cpu'] for r in runs),
            'publish': statistics.mean(r['publish'] for r in runs),
            'p99_median': statistics.median(windows) if windows else float('nan'),
            'p99_worst': max(windows) if windows else float('nan'),
        }
        s = summary[name]
        received = runs[-1]['received']
        extra = f', client got {received["messages"] / args.duration:.0f} msg/s ' \
            f'{received["bytes"] / args.duration / 1e3:.0f} kB/s' if received.get('messages') \
            else ''
        print(f'{name:>10}: CPU {100 * s["cpu"]:5.1f} % of one core (publish thread '
              f'{100 * s["publish"]:4.1f} %), lateness p99 per window: median '
              f'{1e3 * s["p99_median"]:.3f} ms, worst {1e3 * s["p99_worst"]:.3f} ms{extra}')

    def threads(name):
        total: dict = {}
        for run in results[name]:
            for k, v in run['threads'].items():
                total[k] = total.get(k, 0.0) + v / len(results[name])
        return total
    on, off = threads('foxglove'), threads('base')
    deltas = sorted(((on.get(k, 0.0) - off.get(k, 0.0), k) for k in set(on) | set(off)),
                    reverse=True)
    print('foxglove + 1 client, threads that added most: ' + ', '.join(
        f'{k} {100 * d:+.2f} %' for d, k in deltas[:5]))
    base = summary['base']
    added = summary['foxglove']['cpu'] - base['cpu']
    stalled = summary['stalled']['cpu'] - base['cpu']
    markers = base['cpu'] - summary['no markers']['cpu']
    print(f'foxglove + 1 client: {100 * added:+.2f} % of one core (target <= 3 %), '
          f'ratio {summary["foxglove"]["cpu"] / base["cpu"]:.2f}x; lateness p99 median '
          f'{1e3 * summary["foxglove"]["p99_median"]:.3f} vs {1e3 * base["p99_median"]:.3f} '
          'ms')
    print(f'foxglove + stalled client: {100 * stalled:+.2f} % of one core; lateness p99 '
          f'median {1e3 * summary["stalled"]["p99_median"]:.3f} ms, worst '
          f'{1e3 * summary["stalled"]["p99_worst"]:.3f} ms')
    print(f'markers on vs off: {100 * markers:+.2f} % of one core (target <= 1 %)')
    ok = added <= 0.03 and markers <= 0.01
    print('targets met' if ok else 'targets NOT met (see the figures; the machine may be '
          'loaded)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
