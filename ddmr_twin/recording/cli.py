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
``python -m ddmr_twin log info PATH`` and ``log recover IN OUT``: bags without ROS tools.

``info``: duration, start and end, topics with types and counts, the robot recorded and
whether each file was closed cleanly (the pip user's ``ros2 bag info``). ``recover``:
rewrites a file or bag cut by a crash or a full disk into complete, indexed files and a
fresh ``metadata.yaml``, and says how much it recovered.
"""

from __future__ import annotations

from ddmr_twin.arguments import ArgumentParser


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog='python -m ddmr_twin log',
                            description='Inspect and repair MCAP bags (rosbag2 layout).')
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    info = commands.add_parser('info', help='summary of a bag directory or an MCAP file')
    info.add_argument('path', metavar='PATH', help='bag directory or .mcap file')
    recover = commands.add_parser(
        'recover', help='rewrite a truncated bag or file into complete, indexed ones')
    recover.add_argument('source', metavar='IN', help='bag directory or .mcap file')
    recover.add_argument('target', metavar='OUT', help='output bag directory (or a .mcap '
                         'file when IN is a file); never the input')
    return parser


def main(argv: list | None = None) -> int:
    """Run ``log info`` or ``log recover``."""
    import sys
    from ddmr_twin.recording.reading import info_text, recover
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.command == 'info':
        print(info_text(args.path))
        return 0
    reports = recover(args.source, args.target)
    for report in reports:
        print(report.text())
    total = sum(r.messages for r in reports)
    cut = sum(1 for r in reports if not r.source.closed)
    print(f'recovered {total} messages from {len(reports)} file(s), {cut} of them cut; '
          f'{args.target} is complete and indexed' + (
              '' if str(args.target).endswith('.mcap') else ' (metadata.yaml rewritten)'))
    return 0
