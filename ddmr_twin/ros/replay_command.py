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
``python -m ddmr_twin replay``: the node's estimates recomputed from a bag.

``replay IN [--robot NAME|FILE] [--out OUT.mcap] [--foxglove]`` recomputes the node's
hardware-mode estimates from a logged drive (:func:`ddmr_twin.calibration.replay.replay`),
prints the residual summary, and writes the recomputed topics to a new bag or streams them
to Foxglove as the node publishes them (:mod:`ddmr_twin.ros.replay_output`). No rclpy.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import sys
from typing import Sequence

from ddmr_twin.arguments import ArgumentParser, integer, real
from ddmr_twin.calibration.options import add_input_options, path_exists, robot_source


def replay_main(argv: Sequence[str]) -> int:
    """``replay``: the node's estimates recomputed from a bag; summary, optional new bag."""
    from ddmr_twin.calibration.bag import read_drive_log
    from ddmr_twin.calibration.replay import replay
    from ddmr_twin.ros.replay_output import replay_messages

    parser = ArgumentParser(
        prog='python -m ddmr_twin replay',
        description='Recompute the hardware-mode estimates of the node (odometry, measured '
                    'and model drive forces, residuals, loads, chassis forces) from the '
                    'wheel states of a bag, with the given robot parameters; print the '
                    'residual summary and optionally write them to a new bag.')
    parser.add_argument('bag', type=path_exists, metavar='IN',
                        help='rosbag2 directory or .mcap file')
    parser.add_argument('--robot', default=None,
                        help='robot name in config/ or a robot YAML file (default: the robot '
                             'a ddmr_twin node recorded the bag with)')
    parser.add_argument('--out', default=None, metavar='OUT[.mcap]',
                        help='write the recomputed topics to this bag (a rosbag2 directory; '
                             'a trailing .mcap is dropped from its name)')
    parser.add_argument('--heading-deg', type=real('deg', at_least=-360.0, at_most=360.0),
                        default=None, help='initial heading theta_1i on the slope [deg] '
                                           '(default: what a ddmr_twin recording says, else 0)')
    parser.add_argument('--slope-deg', type=real('deg', at_least=-45.0, at_most=45.0),
                        default=None, help='primary slope theta_2p [deg] (default: what a '
                                           'ddmr_twin recording says, else the robot file)')
    parser.add_argument('--json', action='store_true', help='print one JSON line')
    parser.add_argument('--foxglove', action='store_true',
                        help='stream the recomputed topics, force arrows and TF to the Foxglove '
                             'app (WebSocket on 127.0.0.1) at the pace of the bag, starting when '
                             'a client subscribes; the timeline follows the bag')
    parser.add_argument('--rate', type=real('', above=0.0, at_most=1000.0), default=1.0,
                        help='with --foxglove: times real time (default 1)')
    parser.add_argument('--foxglove-port', type=integer(at_least=0, at_most=65535),
                        default=8765,
                        help='with --foxglove: port (default 8765; 0: a free port)')
    add_input_options(parser)
    args = parser.parse_args(argv)
    if not args.foxglove and (args.rate != 1.0 or args.foxglove_port != 8765):
        parser.error('argument --rate/--foxglove-port: only with --foxglove')
    out_dir = None
    if args.out is not None:
        out = Path(args.out).expanduser()
        if out.suffix == '.mcap':
            out = out.with_suffix('')
        if out.exists():
            parser.error(f'argument --out: {args.out}: exists already')
        if not out.parent.is_dir():
            parser.error(f'argument --out: {out.parent}: no such folder')
        out_dir = out
    log = read_drive_log(args.bag, args.joints, args.topic)
    if args.robot is None:
        from ddmr_twin.calibration.bag import recording_robot
        robot = recording_robot(log)
        if robot is None:
            parser.error('argument --robot: required (the bag does not record its robot)')
    else:
        robot, _ = robot_source(args.robot)
    from ddmr_twin.calibration.fit import resolve_terrain
    primary, secondary, heading, terrain = resolve_terrain(
        log, robot, None if args.slope_deg is None else math.radians(args.slope_deg), None,
        None if args.heading_deg is None else math.radians(args.heading_deg))
    changes = {key: value for key, value in (('terrain.slope_primary', primary),
                                             ('terrain.slope_secondary', secondary))
               if value is not None}
    if changes:
        robot = robot.replace(**changes)
    for warning in log.warnings:
        print(f'warning: {warning}', file=sys.stderr)
    result = replay(log, robot, heading)
    summary = result.summary()
    summary['terrain'] = terrain
    if out_dir is not None:
        from ddmr_twin.arguments import will_create
        from ddmr_twin.recording import BagWriter
        will_create(out_dir)            # removed again if the command fails
        namespace = log.topic.rsplit('/joint_states', 1)[0] if log.topic.endswith(
            '/joint_states') else ''
        writer = BagWriter(out_dir.parent, out_dir.name, metadata={
            'robot_name': robot.name, 'source': str(args.bag), 'tool': 'ddmr_twin replay'})
        try:
            for topic, type_name, message, stamp in replay_messages(result, namespace):
                writer.write(topic, type_name, message, stamp)
        finally:
            writer.close()
        summary['out'] = str(out_dir)
    if args.foxglove:
        from ddmr_twin.ros.replay_output import stream_replay
        namespace = log.topic.rsplit('/joint_states', 1)[0] if log.topic.endswith(
            '/joint_states') else ''
        try:
            rows = stream_replay(result, namespace, port=args.foxglove_port, rate=args.rate,
                                 on_ready=lambda text: print(text, flush=True))
        except KeyboardInterrupt:
            print('interrupted', file=sys.stderr)
            return 130
        except (ImportError, RuntimeError) as err:
            print(f'error: Foxglove server: {err}', file=sys.stderr)
            return 2
        print(f'streamed {rows} rows to Foxglove', flush=True)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f'replay of {args.bag} with {robot.name}: {summary["samples"]} samples, '
          f'{summary["duration"]:.1f} s; {terrain}')
    rms, mean = summary['residual_rms'], summary['residual_mean']
    print('  drive force residual (measured - model), while moving:')
    print(f'    left  RMS {rms[0]:8.2f} N   mean {mean[0]:+8.2f} N')
    print(f'    right RMS {rms[1]:8.2f} N   mean {mean[1]:+8.2f} N')
    peak, measured = summary['peak_model_force'], summary['peak_measured_force']
    print(f'  peak drive force, model    {peak[0]:8.1f} / {peak[1]:8.1f} N (left / right)')
    print(f'  peak drive force, measured {measured[0]:8.1f} / {measured[1]:8.1f} N')
    print(f'  smallest traction margin   {summary["min_traction_margin"]:8.3f}')
    if out_dir is not None:
        print(f'wrote {out_dir}')
    return 0


__all__ = ['replay_main']
