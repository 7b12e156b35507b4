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
``python -m ddmr_twin can-emulator``: the CAN emulator as a process of its own.

``python -m ddmr_twin can-emulator --robot nico_bot --interface socketcan --channel vcan0``
(any python-can interface) runs :class:`~ddmr_twin.drive.can.emulator.CanEmulator` until
SIGINT/SIGTERM, ``quit`` on stdin or ``--duration``. It prints one JSON line when ready and
the ground truth at the end, and takes commands as lines on stdin: ``truth`` (print the
ground truth as a JSON line), ``mute left 0.5`` (a motor falls silent for 0.5 s; ``left``,
``right`` or ``both``), ``garbage`` (malformed, unknown and error frames), ``error right
[BITS]`` (an axis error), ``quit``. A bad command line gets a JSON ``error`` line.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

from ddmr_twin.arguments import ArgumentParser, integer, real
from ddmr_twin.config import load_robot
from ddmr_twin.drive.can.emulator import CanEmulator
from ddmr_twin.drive.can.settings import can_settings_from_values, can_values_from_tree, \
    CanSettings
from ddmr_twin.errors import ConfigError


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog='python -m ddmr_twin can-emulator',
        description='A simulated robot on a CAN bus: two motor controllers (ODrive CAN '
                    'Simple or a DBC-described controller) driving the forward model, '
                    'answering the twin node in hardware mode as the real controllers would.')
    parser.add_argument('--robot', default='nico_bot',
                        help='the "true" robot: name in config/ or a YAML file')
    parser.add_argument('--interface', default='socketcan', help='python-can interface')
    parser.add_argument('--channel', default='vcan0', help='python-can channel')
    parser.add_argument('--protocol', choices=('odrive', 'dbc'), default=None,
                        help="default odrive (or the parameter file's can.protocol)")
    parser.add_argument('--firmware', choices=('0.6', '0.5'), default=None,
                        help='ODrive firmware layouts (default 0.6)')
    parser.add_argument('--params-file', default=None,
                        help='take the can.* settings (ids, directions, DBC mapping) from '
                             'this node parameter file, e.g. config/can_dbc_example.yaml')
    parser.add_argument('--noise', type=real(at_least=0.0, at_most=1e3),
                        default=0.0,
                        help='Gaussian noise on reported velocity [rev/s] and current [A]')
    parser.add_argument('--drop-rate', type=real(at_least=0.0, at_most=1.0),
                        default=0.0,
                        help='probability that a feedback frame is not sent (0..1)')
    parser.add_argument('--encoder-rate', type=real('Hz', at_least=1.0, at_most=10000.0),
                        default=100.0,
                        help='encoder feedback rate [Hz] (ODrive default 100)')
    parser.add_argument('--iq-rate', type=real('Hz', at_least=0.0, at_most=10000.0),
                        default=0.0,
                        help='cyclic Iq rate [Hz] (0: on RTR only, the ODrive default)')
    parser.add_argument('--bus-rate', type=real('Hz', at_least=0.0, at_most=10000.0),
                        default=0.0,
                        help='cyclic bus voltage/current rate [Hz] (0: RTR only)')
    parser.add_argument('--watchdog-timeout', type=real('s', at_least=0.0, at_most=60.0),
                        default=0.0,
                        help='[s] without set-points for this an armed axis faults and goes '
                             'IDLE (default 0: off, as a real ODrive ships)')
    parser.add_argument('--control-rate', type=real('Hz', at_least=1.0, at_most=1000.0),
                        default=100.0,
                        help="the node's control_rate: the controllers' input ramp to a "
                             'set-point lasts the time since the previous one, at most 3 '
                             'periods of this (default: %(default)s)')
    parser.add_argument('--duration', type=real('s', at_least=0.0, at_most=1e7,
                                                why='0 runs until stopped'),
                        default=0.0,
                        help='stop after this [s] (0: until SIGINT/SIGTERM or quit)')
    parser.add_argument('--seed', type=integer(at_least=0, at_most=2 ** 32 - 1), default=0,
                        help='noise and drop seed')
    return parser


def _settings_from_file(path: str | None, protocol: str | None,
                        firmware: str | None) -> CanSettings:
    values = {}
    if path:
        import yaml
        try:
            with open(path, encoding='utf-8') as stream:
                tree = yaml.safe_load(stream) or {}
        except (OSError, yaml.YAMLError) as err:
            raise ConfigError(f'--params-file {path}: {err}') from None
        values = can_values_from_tree(tree)
    if protocol is not None:
        values['can.protocol'] = protocol
    if firmware is not None:
        values['can.odrive.firmware'] = firmware
    return can_settings_from_values(values)


SIDES = {'left': 0, 'right': 1, 'both': None}


def _command(emulator: CanEmulator, line: str) -> bool:
    """Run one stdin command (see the module); return True for ``quit``."""
    words = line.split()
    if not words:
        return False
    try:
        if words[0] == 'truth':
            print(json.dumps(emulator.truth()), flush=True)
        elif words[0] == 'mute':
            emulator.mute(SIDES[words[1]], float(words[2]))
        elif words[0] == 'garbage':
            print(json.dumps({'garbage': emulator.inject_garbage()}), flush=True)
        elif words[0] == 'error':
            emulator.inject_error(SIDES[words[1]], int(words[2], 0) if len(words) > 2 else None)
        elif words[0] == 'quit':
            return True
        else:
            print(json.dumps({'error': f'unknown command {words[0]!r}'}), flush=True)
    except (IndexError, KeyError, ValueError) as err:
        print(json.dumps({'error': f'{line.strip()!r}: {err}'}), flush=True)
    return False


def main(argv: list | None = None) -> int:
    """``can-emulator``: run until SIGINT/SIGTERM, ``quit`` on stdin or ``--duration``."""
    parser = _parser()
    args = parser.parse_args(argv)
    settings = _settings_from_file(args.params_file, args.protocol, args.firmware)
    robot = load_robot(args.robot)
    emulator = CanEmulator(robot, args.interface, args.channel, settings, noise=args.noise,
                           drop_rate=args.drop_rate, encoder_rate=args.encoder_rate,
                           iq_rate=args.iq_rate, bus_rate=args.bus_rate,
                           watchdog_timeout=args.watchdog_timeout, seed=args.seed,
                           setpoint_period=1.0 / args.control_rate,
                           bus_options={'fd': settings.fd} if args.interface in (
                               'udp_multicast',) else {})
    done = threading.Event()

    def _stop(signum, frame):
        done.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    emulator.start()
    print(json.dumps({'ready': True, 'robot': robot.name, 'protocol': settings.protocol,
                      'interface': args.interface, 'channel': args.channel}), flush=True)

    def _commands():
        for line in sys.stdin:
            if _command(emulator, line):
                done.set()
                return
        # end of stdin (e.g. /dev/null): keep running

    threading.Thread(target=_commands, name='can_emulator_stdin', daemon=True).start()
    try:
        done.wait(args.duration if args.duration > 0 else None)
    finally:
        truth = emulator.truth()
        emulator.stop()
    print(json.dumps({'final': truth}), flush=True)
    return 0
