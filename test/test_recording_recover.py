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
``log recover`` and ``log info``: files cut at any offset, and a writer killed with SIGKILL.

A cut file is recovered up to its last complete chunk: the test checks the recovered
messages are exactly a prefix of what was written, that the output is complete (rosbags
opens it through metadata.yaml, the mcap reader finds its summary), and that a kill -9
loses at most the flush period.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from ddmr_twin.recording import BagWriter, CAN_FRAME, encode_can_frame
from ddmr_twin.recording.reading import info_text, recover, scan_file
from mcap.reader import make_reader
import pytest
from rosbags.highlevel import AnyReader

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000


def _frame(i: int) -> bytes:
    return encode_can_frame(T0 + i * 500_000, 'can0', i, False, False, False, 4,
                            i.to_bytes(4, 'little'))


def _written_bag(directory) -> Path:
    writer = BagWriter(directory, 'bag', metadata={'robot_name': 'nico_bot', 'mode': 'sim'})
    for i in range(2000):
        writer.write('/ddmr_twin/can/rx', CAN_FRAME, _frame(i), T0 + i * 500_000)
        if i % 250 == 249:
            writer.flush()              # 8 chunks of 250 frames, as the flush period makes
    writer.close()
    return directory / 'bag' / 'bag_0.mcap'


def _ids(bag: Path) -> list:
    with AnyReader([bag]) as reader:
        return [reader.deserialize(raw, c.msgtype).id for c, _, raw in reader.messages()]


def test_files_cut_anywhere_recover_to_a_prefix_of_whole_chunks(tmp_path):
    source = _written_bag(tmp_path)
    data = source.read_bytes()
    for fraction in (0.05, 0.3, 0.55, 0.999):
        cut = tmp_path / f'cut{fraction}'
        cut.mkdir()
        (cut / 'bag_0.mcap').write_bytes(data[:int(len(data) * fraction)])  # no metadata.yaml
        assert 'NOT closed cleanly' in info_text(cut) and 'MISSING' in info_text(cut)
        reports = recover(cut, tmp_path / f'fixed{fraction}')
        ids = _ids(tmp_path / f'fixed{fraction}')       # rosbags reads it via metadata.yaml
        assert ids == list(range(len(ids)))            # a prefix, in order, nothing invented
        assert len(ids) % 250 == 0 and reports[0].messages == len(ids)
        with open(tmp_path / f'fixed{fraction}' / 'bag_0.mcap', 'rb') as stream:
            summary = make_reader(stream).get_summary()
        assert summary.statistics.message_count == len(ids)
    # the cut only hit the summary at 0.999: every message is back
    assert len(_ids(tmp_path / 'fixed0.999')) == 2000
    assert 'closed cleanly' in info_text(tmp_path / 'fixed0.3')


def test_recover_refuses_to_overwrite_and_handles_single_files(tmp_path):
    source = _written_bag(tmp_path)
    with pytest.raises(Exception, match='differ'):
        recover(source.parent, source.parent)
    reports = recover(source, tmp_path / 'one.mcap')
    assert reports[0].messages == 2000 and scan_file(tmp_path / 'one.mcap').closed
    with pytest.raises(Exception, match='never overwrites'):
        recover(source, tmp_path / 'one.mcap')


def test_log_commands_print_and_fail_in_one_line(tmp_path):
    source = _written_bag(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    run = lambda *a: subprocess.run([sys.executable, '-m', 'ddmr_twin', 'log', *a],  # noqa
                                    capture_output=True, text=True, env=env, cwd=REPO)
    shown = run('info', str(source.parent))
    assert shown.returncode == 0
    assert 'nico_bot (sim mode)' in shown.stdout and '2000 msgs' in shown.stdout
    assert '(1700000000000000000)' in shown.stdout and '(1700000000999500000)' in shown.stdout
    missing = run('info', str(tmp_path / 'nothing'))
    assert missing.returncode == 2 and missing.stderr.startswith('error: ')
    assert len(missing.stderr.splitlines()) == 1
    fixed = run('recover', str(source.parent), str(tmp_path / 'out'))
    assert fixed.returncode == 0 and 'recovered 2000 messages' in fixed.stdout


WRITER = textwrap.dedent("""
    import sys, time
    from ddmr_twin.recording import BagWriter, CAN_FRAME, encode_can_frame
    writer = BagWriter(sys.argv[1], 'bag', flush_period=0.2)
    i = 0
    print('started', flush=True)
    while True:
        now = time.time_ns()
        writer.write('/can/rx', CAN_FRAME, encode_can_frame(now, 'can0', i, False, False,
                     False, 0, b''), now)
        i += 1
        time.sleep(0.001)
""")


def test_kill_minus_9_loses_at_most_the_flush_period(tmp_path):
    process = subprocess.Popen([sys.executable, '-c', WRITER, str(tmp_path)],
                               env=dict(os.environ, PYTHONPATH=str(REPO)),
                               stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == 'started'
    time.sleep(0.8)
    killed_ns = time.time_ns()
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=10)
    recover(tmp_path / 'bag', tmp_path / 'fixed')
    with AnyReader([tmp_path / 'fixed']) as reader:
        stamps = [stamp for _, stamp, _ in reader.messages()]
        ids = [reader.deserialize(raw, c.msgtype).id for c, _, raw in reader.messages()]
    assert ids == list(range(len(ids))) and len(ids) > 100
    # lost: the open chunk (< flush period 0.2 s) plus scheduling slack on a shared machine
    assert (killed_ns - stamps[-1]) * 1e-9 < 0.2 + 0.15
