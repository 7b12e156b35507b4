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
One stream of decoded messages from any bag: MCAP, rosbag2 sqlite3 or ROS 1, without rclpy.

A bag is a rosbag2 directory (``metadata.yaml`` plus ``*.mcap`` or ``*.db3`` files), one
``.mcap`` or ``.db3`` file, or a ROS 1 ``.bag`` file (:func:`bag_format` tells them apart
by their magic bytes). MCAP (the node's own format) is read here as a stream with
``mcap_ros2``'s decoders built from the schemas stored in the file (so any driver's
messages work) plus fast decoders where given; a truncated file (a recorder killed
mid-write, no summary section) is read up to the damage and the loss is reported as a
warning. sqlite3 and ROS 1 bags are read through ``rosbags`` (its AnyReader).
:func:`iter_messages` yields :class:`BagMessage`; what reading found (files, topics,
metadata records, warnings) goes into a :class:`BagContents`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import struct
from typing import Callable, Iterable, Iterator

from ddmr_twin.errors import LogError

MCAP_MAGIC = b'\x89MCAP0\r\n'
SQLITE_MAGIC = b'SQLite format 3\x00'
ROSBAG1_MAGIC = b'#ROSBAG V2.0'


@dataclass
class BagMessage:
    """One decoded message."""

    topic: str
    type_name: str
    log_time_ns: int
    message: object


@dataclass
class BagContents:
    """The files of one bag and what reading them found."""

    path: Path
    files: list
    warnings: list = field(default_factory=list)
    topics: dict = field(default_factory=dict)     # topic -> type name
    metadata: dict = field(default_factory=dict)   # MCAP metadata records: name -> dict
    message_count: int = 0                         # messages of every topic
    storage: str = ''                              # 'mcap', 'sqlite3' or 'rosbag1'


def bag_format(path: str | os.PathLike) -> str:
    """
    Return the storage of a bag: 'mcap', 'sqlite3' (rosbag2 .db3) or 'rosbag1' (.bag).

    By the files' magic bytes (a rosbag2 directory: its files), not by their names alone;
    LogError names what was found for anything else.
    """
    path = Path(path)
    if path.is_dir():
        candidates = sorted(path.glob('*.mcap')) + sorted(path.glob('*.db3'))
        if not candidates:
            raise LogError(f'{path}: no .mcap or .db3 files in this bag directory')
        path = candidates[0]
    elif not path.is_file():
        raise LogError(f'{path}: no such bag (expected a rosbag2 directory, a .mcap, .db3 '
                       'or ROS 1 .bag file)')
    try:
        with open(path, 'rb') as stream:
            head = stream.read(16)
    except OSError as err:
        raise LogError(f'{path}: cannot read: {err.strerror or err}') from err
    if head.startswith(MCAP_MAGIC):
        return 'mcap'
    if head.startswith(SQLITE_MAGIC):
        return 'sqlite3'
    if head.startswith(ROSBAG1_MAGIC):
        return 'rosbag1'
    raise LogError(f'{path}: not a bag this package reads (MCAP, rosbag2 sqlite3 or ROS 1 '
                   f'bag; the file starts with {head[:8]!r})')


def bag_files(path: str | os.PathLike) -> list:
    """Return the files of a bag directory (rosbag2 order, then _2 before _10) or ``path``."""
    if bag_format(path) == 'mcap':
        from ddmr_twin.recording.reading import bag_files as mcap_files
        return list(mcap_files(path)[1])
    path = Path(path)
    return sorted(path.glob('*.db3')) if path.is_dir() else [path]


def iter_messages(path: str | os.PathLike,
                  topics: Iterable[str] | Callable[[str, str], bool] | None = None,
                  contents: BagContents | None = None,
                  fast_decoders: dict | None = None) -> Iterator[BagMessage]:
    """
    Decode the messages of ``topics`` (all when None) in file order.

    ``topics`` is a collection of topic names or a predicate ``(topic, type_name) -> bool``.
    ``fast_decoders`` maps a type name to a function ``bytes -> message or None`` tried
    before the generic decoder (None from it: the generic decoder decodes).

    MCAP is read here as a stream (fast, and a damaged or truncated file is read up to the
    damage; ``contents.warnings`` says so); rosbag2 sqlite3 and ROS 1 bags through
    ``rosbags`` (its AnyReader, in time order).
    """
    if topics is None or callable(topics):
        selected = topics
    else:
        names = set(topics)

        def selected(topic, type_name):
            return topic in names
    contents = contents if contents is not None else BagContents(Path(path), [])
    storage = bag_format(path)
    contents.storage = storage
    if storage == 'mcap':
        yield from _iter_mcap(path, selected, contents, fast_decoders)
    else:
        yield from _iter_rosbags(path, selected, contents, storage)


def _iter_rosbags(path, selected, contents: BagContents, storage: str):
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import get_typestore, Stores
    except ImportError as err:         # pragma: no cover - a runtime dependency
        raise LogError(f'{path}: a {storage} bag needs the rosbags package '
                       '(pip install rosbags)') from err
    contents.files = bag_files(path)
    store = Stores.ROS1_NOETIC if storage == 'rosbag1' else Stores.ROS2_JAZZY
    try:
        reader = AnyReader([Path(path)], default_typestore=get_typestore(store))
        reader.open()
    except Exception as err:  # noqa: B902 - rosbags raises its own error types
        raise LogError(f'{path}: cannot read this {storage} bag ({type(err).__name__}: '
                       f'{err})') from err
    try:
        for connection in reader.connections:
            contents.topics.setdefault(connection.topic, _ros2_type(connection.msgtype))
        wanted = [c for c in reader.connections
                  if selected is None or selected(c.topic, _ros2_type(c.msgtype))]
        contents.message_count += sum(c.msgcount for c in reader.connections)
        count = 0
        try:
            for connection, stamp, raw in reader.messages(connections=wanted):
                type_name = _ros2_type(connection.msgtype)
                if selected is not None and not selected(connection.topic, type_name):
                    continue
                yield BagMessage(connection.topic, type_name, int(stamp),
                                 reader.deserialize(raw, connection.msgtype))
                count += 1
        except Exception as err:  # noqa: B902 - a damaged database or chunk
            contents.warnings.append(
                f'{Path(path).name}: damaged ({type(err).__name__}: {err}); read {count} '
                'messages of the selected topics up to the damage')
    finally:
        reader.close()


def _ros2_type(name: str) -> str:
    """ROS 1 type names (sensor_msgs/JointState) in the ROS 2 spelling the readers use."""
    if '/msg/' in name or name.count('/') != 1:
        return name
    package, message = name.split('/')
    return f'{package}/msg/{message}'


def _iter_mcap(path, selected, contents: BagContents, fast_decoders):
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    contents.files = bag_files(path)
    factory = DecoderFactory()
    for file in contents.files:
        schemas: dict = {}
        channels: dict = {}
        decoders: dict = {}
        count = 0
        try:
            with open(file, 'rb') as stream:
                for record in StreamReader(stream, record_size_limit=1 << 30).records:
                    if isinstance(record, Message):
                        contents.message_count += 1
                        channel = channels.get(record.channel_id)
                        if channel is None:
                            continue
                        schema = schemas.get(channel.schema_id)
                        type_name = schema.name if schema is not None else ''
                        if selected is not None and not selected(channel.topic, type_name):
                            continue
                        decoder = decoders.get(channel.id)
                        if decoder is None:
                            decoder = factory.decoder_for(channel.message_encoding, schema)
                            if decoder is None:
                                continue
                            fast = (fast_decoders or {}).get(type_name)
                            if fast is not None and channel.message_encoding == 'cdr':
                                decoder = _with_fallback(fast, decoder)
                            decoders[channel.id] = decoder
                        yield BagMessage(channel.topic, type_name, record.log_time,
                                         decoder(record.data))
                        count += 1
                    elif isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                        schema = schemas.get(record.schema_id)
                        contents.topics.setdefault(record.topic,
                                                   schema.name if schema is not None else '')
                    elif isinstance(record, Metadata):
                        contents.metadata.setdefault(record.name, dict(record.metadata))
        except OSError as err:
            raise LogError(f'{file}: cannot read: {err.strerror or err}') from err
        except Exception as err:  # noqa: B902 - mcap raises many types on damaged data
            contents.warnings.append(
                f'{file.name}: damaged or truncated ({type(err).__name__}: {err}); read '
                f'{count} messages of the selected topics up to the damage')


def _with_fallback(fast, generic):
    def decode(data):
        try:
            message = fast(data)
        except (struct.error, ValueError, IndexError):
            message = None
        return message if message is not None else generic(data)
    return decode


def message_stamp_ns(message, log_time_ns: int) -> int:
    header = getattr(message, 'header', None)
    stamp = getattr(header, 'stamp', None)
    if stamp is None:
        return log_time_ns
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns > 0 else log_time_ns


def list_topics(path: str | os.PathLike) -> BagContents:
    """Topics and types of a bag (reads the whole stream, decodes nothing)."""
    contents = BagContents(Path(path), [])
    for _ in iter_messages(path, topics=(), contents=contents):
        pass
    return contents


__all__ = ['bag_files', 'bag_format', 'BagContents', 'BagMessage', 'iter_messages', 'list_topics',
           'message_stamp_ns']
