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
Reading bags without ROS: ``log info`` and ``log recover``.

:func:`scan_file` reads an MCAP file record by record and stops cleanly where a crash cut
it (a chunk is complete or not at all), so it reads closed and unfinished files alike.
:func:`recover` rewrites what is readable into complete, indexed files (summary, chunk and
message indexes, statistics) and writes the bag's ``metadata.yaml`` again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import datetime
from pathlib import Path
from typing import Callable

from ddmr_twin.errors import LogError
from ddmr_twin.recording.bag import METADATA_NAME
from ddmr_twin.recording.rosbag2_metadata import (bag_metadata, dump_yaml, METADATA_FILE,
                                                  write_metadata_yaml)

MAGIC = b'\x89MCAP0\r\n'


@dataclass
class TopicSummary:
    """One channel of a file: topic, type, count, the channel's rosbag2 metadata."""

    name: str
    type: str  # noqa: A003 - the ROS field name
    message_count: int = 0
    offered_qos_profiles: list = field(default_factory=list)
    type_description_hash: str = ''


@dataclass
class FileScan:
    """What :func:`scan_file` found in one MCAP file."""

    path: Path
    size: int
    profile: str = ''
    library: str = ''
    closed: bool = False            # footer and closing magic present
    readable_bytes: int = 0         # the prefix of complete records
    error: str = ''                 # why reading stopped early ('' when closed cleanly)
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    topics: dict = field(default_factory=dict)      # channel id -> TopicSummary
    metadata: dict = field(default_factory=dict)    # name -> {key: value}
    compression: str = ''


def _qos(channel) -> list:
    import yaml
    text = channel.metadata.get('offered_qos_profiles', '')
    try:
        value = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return value if isinstance(value, list) else []


def scan_file(path, on_record: Callable | None = None) -> FileScan:
    """
    Read ``path`` to its end or to where it was cut; ``on_record(record)`` sees each record.

    Records of a chunk are seen only when the whole chunk is readable.
    """
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.records import Header as McapHeader
    from mcap.stream_reader import StreamReader

    path = Path(path)
    try:
        size = path.stat().st_size
        stream = open(path, 'rb')
    except OSError as err:
        raise LogError(f'{path}: {err.strerror}') from None
    scan = FileScan(path, size)
    schemas: dict = {}
    with stream:
        if stream.read(len(MAGIC)) != MAGIC:
            raise LogError(f'{path}: not an MCAP file (no MCAP magic at the start)')
        stream.seek(0)
        chunk_compression = _chunk_compression_probe(path)
        scan.compression = chunk_compression
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Message):
                    topic = scan.topics.get(record.channel_id)
                    if topic is not None:
                        topic.message_count += 1
                    scan.message_count += 1
                    stamp = record.log_time
                    if scan.start_ns is None or stamp < scan.start_ns:
                        scan.start_ns = stamp
                    if scan.end_ns is None or stamp > scan.end_ns:
                        scan.end_ns = stamp
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    if record.id not in scan.topics:
                        schema = schemas.get(record.schema_id)
                        scan.topics[record.id] = TopicSummary(
                            record.topic, schema.name if schema else '', 0, _qos(record),
                            record.metadata.get('topic_type_hash', ''))
                elif isinstance(record, Metadata):
                    scan.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, McapHeader):
                    scan.profile, scan.library = record.profile, record.library
                elif isinstance(record, Footer):
                    scan.closed = True
                if on_record is not None:
                    on_record(record)
                scan.readable_bytes = stream.tell()
            scan.readable_bytes = size
        except Exception as err:  # noqa: B902 - any damage ends the readable prefix
            scan.error = f'{type(err).__name__}: {err}' if str(err) else type(err).__name__
            scan.closed = False
    return scan


def _chunk_compression_probe(path: Path) -> str:
    """Return the compression of the first chunk ('' if none is readable)."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader
    try:
        with open(path, 'rb') as stream:
            for record in StreamReader(stream, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    return record.compression
    except Exception:  # noqa: B902 - a damaged file: no chunk to learn from
        pass
    return ''


def bag_files(path) -> tuple:
    """Return (bag directory or None, the MCAP files in order) of a file or bag path."""
    import yaml
    path = Path(path)
    if path.is_file():
        return None, [path]
    if not path.is_dir():
        raise LogError(f'{path}: no such file or bag directory')
    metadata_path = path / METADATA_FILE
    names = []
    if metadata_path.is_file():
        try:
            info = yaml.safe_load(metadata_path.read_text(encoding='utf-8'))
            names = list(info['rosbag2_bagfile_information']['relative_file_paths'])
        except (yaml.YAMLError, KeyError, TypeError, OSError):
            names = []
    files = [path / name for name in names if (path / name).is_file()]
    for extra in sorted(path.glob('*.mcap'), key=_file_index):
        if extra not in files:
            files.append(extra)
    if not files:
        raise LogError(f'{path}: no .mcap files in the directory')
    return path, files


def _file_index(path: Path) -> tuple:
    stem = path.stem
    head, _, tail = stem.rpartition('_')
    return (head, int(tail)) if tail.isdigit() else (stem, -1)


def _topics_of(scans: list) -> list:
    topics: dict = {}
    for scan in scans:
        for summary in scan.topics.values():
            entry = topics.setdefault(summary.name, {
                'name': summary.name, 'type': summary.type,
                'offered_qos_profiles': summary.offered_qos_profiles,
                'type_description_hash': summary.type_description_hash, 'message_count': 0})
            entry['message_count'] += summary.message_count
    return list(topics.values())


def metadata_from_scans(scans: list) -> dict:
    """Return ``rosbag2_bagfile_information`` of the scanned files."""
    return bag_metadata(_topics_of(scans), [{
        'path': s.path.name, 'start_ns': s.start_ns, 'end_ns': s.end_ns,
        'message_count': s.message_count} for s in scans])


def _utc(nanoseconds: int) -> str:
    moment = datetime.datetime.fromtimestamp(nanoseconds / 1e9, tz=datetime.timezone.utc)
    return moment.strftime('%Y-%m-%d %H:%M:%S.%f')[:-3] + ' UTC'


def _mib(size: int) -> str:
    return f'{size / 1024 / 1024:.2f} MiB' if size >= 1024 * 1024 else f'{size / 1024:.1f} KiB'


def info_text(path) -> str:
    """Return the ``log info`` report of a bag directory or an MCAP file."""
    import yaml
    directory, files = bag_files(path)
    scans = [scan_file(f) for f in files]
    lines = [f'bag:          {Path(path)}']
    if directory is not None:
        present = (directory / METADATA_FILE).is_file()
        lines.append(f'metadata:     {METADATA_FILE} ' + (
            'present' if present else 'MISSING (python -m ddmr_twin log recover rewrites it)'))
    lines.append('files:')
    for scan in scans:
        state = 'closed cleanly' if scan.closed else (
            f'NOT closed cleanly: readable up to byte {scan.readable_bytes} of {scan.size}'
            + (f' ({scan.error})' if scan.error else ''))
        lines.append(f'  {scan.path.name}  {_mib(scan.size)}, {scan.message_count} messages, '
                     f'{state}')
    explain = next((s.metadata[METADATA_NAME] for s in scans if METADATA_NAME in s.metadata),
                   None)
    if explain:
        robot = explain.get('robot_name', '?')
        mode = explain.get('mode', '')
        lines.append(f'robot:        {robot}' + (f' ({mode} mode)' if mode else ''))
        try:
            parameters = yaml.safe_load(explain.get('parameters', '') or '{}') or {}
        except yaml.YAMLError:
            parameters = {}
        if isinstance(parameters, dict) and parameters:
            lines.append(f'parameters:   {len(parameters)} node parameters recorded')
    starts = [s.start_ns for s in scans if s.start_ns is not None]
    ends = [s.end_ns for s in scans if s.end_ns is not None]
    total = sum(s.message_count for s in scans)
    if starts:
        start, end = min(starts), max(ends)
        lines.append(f'duration:     {(end - start) * 1e-9:.3f} s')
        lines.append(f'start:        {_utc(start)} ({start})')
        lines.append(f'end:          {_utc(end)} ({end})')
    else:
        lines.append('duration:     no messages')
    lines.append(f'messages:     {total}')
    topics = _topics_of(scans)
    lines.append(f'topics:       {len(topics)}')
    width = max((len(t['name']) for t in topics), default=0)
    type_width = max((len(t['type']) for t in topics), default=0)
    for topic in sorted(topics, key=lambda t: t['name']):
        lines.append(f'  {topic["name"]:<{width}}  {topic["type"]:<{type_width}}  '
                     f'{topic["message_count"]:>8} msgs')
    return '\n'.join(lines)


@dataclass
class RecoveryReport:
    """What :func:`recover` did, file by file."""

    source: FileScan
    output: Path
    messages: int

    def text(self) -> str:
        scan = self.source
        if scan.closed:
            state = 'was closed cleanly; rewritten'
        else:
            lost = scan.size - scan.readable_bytes
            state = (f'was cut: recovered the first {scan.readable_bytes} of {scan.size} '
                     f'bytes, dropped {lost} bytes of unfinished tail')
        span = ''
        if scan.start_ns is not None:
            span = f', {(scan.end_ns - scan.start_ns) * 1e-9:.3f} s up to {_utc(scan.end_ns)}'
        return (f'{scan.path.name}: {state}; {self.messages} messages on '
                f'{len(scan.topics)} topics{span} -> {self.output}')


def _compression_type(name: str):
    from mcap.writer import CompressionType
    return {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}.get(
        name, CompressionType.NONE)


def recover_file(source: Path, target: Path) -> tuple:
    """Rewrite the readable part of ``source`` as a complete file; (scan, report)."""
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
    from mcap.writer import Writer
    from ddmr_twin.recording.bag import library_identifier

    probe = scan_file(source)
    try:
        stream = open(target, 'xb')
    except FileExistsError:
        raise LogError(f'{target}: exists already (recover never overwrites)') from None
    except OSError as err:
        raise LogError(f'{target}: {err.strerror}') from None
    written = {'messages': 0}
    schema_ids: dict = {}
    channel_ids: dict = {}
    with stream:
        writer = Writer(stream, compression=_compression_type(probe.compression or 'zstd'),
                        chunk_size=4 * 1024 * 1024)
        started = []

        def copy(record) -> None:
            if isinstance(record, Header):
                writer.start(profile=record.profile or 'ros2',
                             library=record.library or library_identifier())
                started.append(True)
                return
            if not started:
                writer.start(profile='ros2', library=library_identifier())
                started.append(True)
            if isinstance(record, Schema):
                if record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding,
                                                                   record.data)
            elif isinstance(record, Channel):
                if record.id not in channel_ids:
                    channel_ids[record.id] = writer.register_channel(
                        record.topic, record.message_encoding,
                        schema_ids.get(record.schema_id, 0), dict(record.metadata))
            elif isinstance(record, Message):
                channel = channel_ids.get(record.channel_id)
                if channel is not None:
                    writer.add_message(channel, record.log_time, record.data,
                                       record.publish_time, record.sequence)
                    written['messages'] += 1
            elif isinstance(record, Metadata):
                if record.name != 'rosbag2':
                    writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Attachment):
                writer.add_attachment(record.log_time, record.create_time, record.name,
                                      record.media_type, record.data)

        scan = scan_file(source, copy)
        if not started:
            writer.start(profile='ros2', library=library_identifier())
        writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(
            metadata_from_scans([_renamed(scan, target)]))})
        writer.finish()
    return scan, RecoveryReport(scan, target, written['messages'])


def _renamed(scan: FileScan, target: Path) -> FileScan:
    copy = FileScan(**{**scan.__dict__})
    copy.path = target
    return copy


def recover(source, target) -> list:
    """
    Recover a file or a bag directory into ``target``; return the RecoveryReports.

    ``source`` a file and ``target`` ending in ``.mcap``: one file. Otherwise ``target`` is a
    bag directory (created; it must not hold the files already) that receives every file of
    ``source`` under its own name and a new ``metadata.yaml``. ``source`` is never changed.
    """
    source, target = Path(source), Path(target)
    directory, files = bag_files(source)
    if target.resolve() == source.resolve() or (directory is not None and target.resolve() in [
            f.resolve() for f in files]):
        raise LogError(f'{target}: the output must differ from the input')
    if directory is None and target.suffix == '.mcap':
        scan, report = recover_file(files[0], target)
        return [report]
    if target.exists() and not target.is_dir():
        raise LogError(f'{target}: exists and is not a directory')
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise LogError(f'{target}: {err.strerror}') from None
    reports, scans = [], []
    for path in files:
        scan, report = recover_file(path, target / path.name)
        reports.append(report)
        scans.append(_renamed(scan, target / path.name))
    write_metadata_yaml(target, metadata_from_scans(scans))
    return reports
