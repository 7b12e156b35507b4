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
rosbag2 bag directories of MCAP files, as ``ros2 bag record -s mcap`` writes them (Jazzy).

Layout: ``<directory>/<name>/<name>_<n>.mcap`` (``n`` from 0, a new file on rotation) and
``metadata.yaml`` (``rosbag2_bagfile_information``, version 9). Each MCAP file has profile
``ros2``; one schema per type (encoding ``ros2msg``, the full definition, see
:mod:`.definitions`); one channel per topic (message encoding ``cdr``, metadata
``offered_qos_profiles`` in rosbag2's YAML and ``topic_type_hash``); messages with log and
publish times; a ``ddmr_twin`` metadata record (what the caller passes: the robot file and
the node's parameters) and, on close, the ``rosbag2`` metadata record with the
``serialized_metadata`` that ``ros2 bag reindex`` and ``ros2 bag info`` read.

Crash safety: the MCAP writer keeps the open chunk in memory, so the chunk is closed, written
and the file flushed (and fsync'ed) every ``flush_period`` seconds: after a ``kill -9`` at
most that much is lost and ``python -m ddmr_twin log recover`` makes the rest a complete,
indexed file.
"""

from __future__ import annotations

import os
from pathlib import Path
import struct
import threading
import time
from typing import Callable

from ddmr_twin.errors import LogError
from ddmr_twin.recording.definitions import message_definition, type_description_hash
from ddmr_twin.recording.rosbag2_metadata import (bag_metadata, dump_yaml, qos_profile,
                                                  write_metadata_yaml)

COMPRESSIONS = ('zstd', 'lz4', 'none')
METADATA_NAME = 'ddmr_twin'         # the MCAP metadata record that explains the file
# bytes of a message record besides its data, plus its message index entry
_MESSAGE_OVERHEAD = 31 + 16


def _compression(name: str):
    from mcap.writer import CompressionType
    try:
        return {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}[name]
    except KeyError:
        raise LogError(f'compression {name!r}: expected one of {", ".join(COMPRESSIONS)}') \
            from None


def library_identifier() -> str:
    """Return the MCAP header's library field."""
    try:
        from importlib.metadata import version
        mcap_version = version('mcap')
    except Exception:  # noqa: B902 - metadata lookups raise several types
        mcap_version = 'unknown'
    return f'ddmr_twin recording; mcap-python/{mcap_version}'


def check_name(name: str) -> str:
    """Refuse a bag name that would leave its directory."""
    if not name or name in ('.', '..') or '/' in name or os.sep in name or '\0' in name:
        raise LogError(f'bag name {name!r}: must be a plain name (no path separators)')
    return name


_MESSAGE_HEAD = struct.Struct('<BQHIQQ')   # opcode, length, channel, sequence, log, publish
_MCAP_INTERNALS = ('_Writer__statistics', '_Writer__chunk_builder', '_Writer__chunk_size',
                   '_Writer__finalize_chunk')


def _message_appender(writer) -> Callable:
    """
    Return ``add(channel_id, log_time, data, publish_time)`` for ``writer``.

    ``mcap.writer.Writer.add_message`` builds a record object and packs it field by field
    (about 6 us a message, most of the recorder's cost at thousands of CAN frames/s). The
    appender does the same bookkeeping (statistics, the chunk's message index and times)
    and packs the record in one struct call, into the writer's own open chunk: the file
    is byte for byte what ``add_message`` writes (a test compares them). With an mcap
    version whose internals differ it falls back to ``add_message``.
    """
    if not all(hasattr(writer, name) for name in _MCAP_INTERNALS):
        return writer.add_message
    from mcap.records import MessageIndex
    statistics = writer._Writer__statistics
    chunk = writer._Writer__chunk_builder
    chunk_size = writer._Writer__chunk_size
    finalize = writer._Writer__finalize_chunk
    counts = statistics.channel_message_counts
    if chunk is None or not hasattr(chunk, 'record_writer') or \
            not hasattr(chunk.record_writer, '_buffer'):
        return writer.add_message
    pack = _MESSAGE_HEAD.pack

    def add(channel_id: int, log_time: int, data: bytes, publish_time: int) -> None:
        if statistics.message_count == 0:
            statistics.message_start_time = log_time
        elif log_time < statistics.message_start_time:
            statistics.message_start_time = log_time
        if log_time > statistics.message_end_time:
            statistics.message_end_time = log_time
        counts[channel_id] += 1
        statistics.message_count += 1
        if chunk.num_messages == 0:
            chunk.message_start_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        index = chunk.message_indices.get(channel_id)
        if not index:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id,
                                                                     records=[])
        buffer = chunk.record_writer._buffer
        offset = buffer.tell()
        index.records.append((log_time, offset))
        chunk.num_messages += 1
        buffer.write(pack(5, 22 + len(data), channel_id, 0, log_time, publish_time))
        buffer.write(data)
        if offset + 31 + len(data) > chunk_size:
            finalize()
    return add


class _File:
    """One open MCAP file of the bag."""

    def __init__(self, path: Path, compression: str, metadata: dict) -> None:
        from mcap.well_known import Profile
        from mcap.writer import Writer
        self.path = path
        self.stream = open(path, 'xb')
        self.writer = Writer(self.stream, compression=_compression(compression),
                             chunk_size=4 * 1024 * 1024)
        self.writer.start(profile=Profile.ROS2, library=library_identifier())
        if metadata:
            self.writer.add_metadata(METADATA_NAME, {str(k): str(v) for k, v in
                                                     metadata.items()})
        self.writer.flush()
        self.add_message = _message_appender(self.writer)
        self.schemas: dict = {}
        self.channels: dict = {}
        self.start_ns = None
        self.end_ns = None
        self.message_count = 0
        self.pending_bytes = 0
        self.opened = time.monotonic()

    def size(self, topics: int) -> int:
        # written + open chunk + the rosbag2 metadata record written on close
        return self.stream.tell() + self.pending_bytes + 1024 + 1024 * topics

    def info(self) -> dict:
        return {'path': self.path.name, 'start_ns': self.start_ns, 'end_ns': self.end_ns,
                'message_count': self.message_count}


class BagWriter:
    """
    Write a rosbag2 bag directory ``<directory>/<name>/`` of MCAP files.

    ``write(topic, type_name, message, log_time_ns, publish_time_ns=None)``: ``message`` is
    an rclpy message (serialised with rclpy, imported only then), a plain dict tree (encoded
    with mcap_ros2 from the schema, no rclpy needed) or already serialised CDR bytes.
    Rotation to ``<name>_<n+1>.mcap`` when a file exceeds ``max_size_mb`` [MiB] or spans
    ``max_duration`` [s] of log time (0: off). Thread-safe (one lock); ``close()`` finishes
    the file (summary, indexes) and writes ``metadata.yaml``. OSError (disk full, no
    permission) becomes :class:`LogError` and the writer stays failed.
    """

    def __init__(self, directory, name: str, *, compression: str = 'zstd',
                 max_size_mb: float = 0, max_duration: float = 0, flush_period: float = 1.0,
                 metadata: dict | None = None, fsync: bool = True) -> None:
        _compression(compression)
        check_name(name)
        if not (flush_period > 0.0):
            raise LogError(f'flush_period {flush_period!r}: must be > 0 s')
        self.directory = Path(directory)
        self.name = name
        self.path = self.directory / name
        self.compression = compression
        self.max_size = int(max_size_mb * 1024 * 1024) if max_size_mb else 0
        self.max_duration_ns = int(max_duration * 1e9) if max_duration else 0
        self.flush_period = float(flush_period)
        self.metadata = dict(metadata or {})
        self.fsync = fsync
        self._lock = threading.Lock()
        self._topics: dict = {}         # topic -> dict (type, qos, hash, count)
        self._files: list = []
        self._file: _File | None = None
        self._encoders: dict = {}
        self._serialize = None
        self._last_flush = time.monotonic()
        self.failed: LogError | None = None
        self.closed = False
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self.path.mkdir()
            self._open_file()
            self._write_metadata_yaml()
        except FileExistsError:
            raise LogError(f'{self.path}: a bag of this name exists already') from None
        except OSError as err:
            raise LogError(f'{err.filename or self.path}: {err.strerror or err}') from err

    # topics and files --------------------------------------------------------------------
    def declare_topic(self, topic: str, type_name: str, offered_qos: list | None = None) -> None:
        """Register a topic (its type, the QoS profiles offered); write() does it by default."""
        with self._lock:
            self._declare(topic, type_name, offered_qos)

    def _declare(self, topic: str, type_name: str, offered_qos) -> dict:
        info = self._topics.get(topic)
        if info is None:
            info = {'name': topic, 'type': type_name,
                    'offered_qos_profiles': list(offered_qos or [qos_profile()]),
                    'type_description_hash': type_description_hash(type_name),
                    'definition': message_definition(type_name), 'message_count': 0}
            self._topics[topic] = info
        elif info['type'] != type_name:
            raise LogError(f'{topic}: recorded as {info["type"]}, not {type_name}')
        return info

    def _channel(self, topic: str, info: dict) -> int:
        file = self._file
        channel = file.channels.get(topic)
        if channel is None:
            import yaml  # noqa: F401 - dump_yaml needs it; fail here, not mid-chunk
            from mcap.well_known import MessageEncoding, SchemaEncoding
            schema = file.schemas.get(info['type'])
            if schema is None:
                schema = file.writer.register_schema(
                    info['type'], SchemaEncoding.ROS2, info['definition'].encode('utf-8'))
                file.schemas[info['type']] = schema
            channel = file.writer.register_channel(
                topic, MessageEncoding.CDR, schema, metadata={
                    'offered_qos_profiles': dump_yaml(info['offered_qos_profiles']),
                    'topic_type_hash': info['type_description_hash']})
            file.channels[topic] = channel
            file.pending_bytes += len(info['definition']) + 1024     # schema + channel
        return channel

    def _open_file(self) -> None:
        index = len(self._files)
        path = self.path / f'{self.name}_{index}.mcap'
        self._file = _File(path, self.compression, self.metadata)
        self._files.append(self._file)

    def _finish_file(self) -> None:
        file = self._file
        self._file = None
        try:
            file.writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(
                self._metadata())})
            file.writer.finish()
            file.stream.flush()
            if self.fsync:
                os.fsync(file.stream.fileno())
        finally:
            file.stream.close()

    def _metadata(self) -> dict:
        return bag_metadata(list(self._topics.values()), [f.info() for f in self._files])

    def _write_metadata_yaml(self) -> None:
        write_metadata_yaml(self.path, self._metadata())

    # writing -----------------------------------------------------------------------------
    def _encode(self, type_name: str, message, definition: str) -> bytes:
        if isinstance(message, (bytes, bytearray, memoryview)):
            return bytes(message)
        if isinstance(message, dict):
            encoder = self._encoders.get(type_name)
            if encoder is None:
                from mcap_ros2._dynamic import serialize_dynamic
                encoder = serialize_dynamic(type_name, definition)[type_name]
                self._encoders[type_name] = encoder
            try:
                return encoder(message)
            except (TypeError, ValueError, KeyError, AttributeError) as err:
                raise LogError(f'{type_name}: cannot encode {message!r:.80}: {err}') from err
        if self._serialize is None:
            from rclpy.serialization import serialize_message
            self._serialize = serialize_message
        return self._serialize(message)

    def write(self, topic: str, type_name: str, message, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Write one message; its log time decides rotation by duration."""
        self.write_batch(((topic, type_name, message, log_time_ns, publish_time_ns),))

    def write_batch(self, items) -> int:
        """
        Write ``(topic, type_name, message, log_time_ns, publish_time_ns)`` tuples in order.

        One lock and one flush check for the lot (the recorder thread drains its queue this
        way); returns the number written.
        """
        with self._lock:
            if self.failed is not None:
                raise self.failed
            if self.closed:
                raise LogError(f'{self.path}: the bag is closed')
            count = 0
            topics = self._topics
            try:
                for topic, type_name, message, log_time_ns, publish_time_ns in items:
                    info = topics.get(topic)
                    if info is None or info['type'] != type_name:
                        info = self._declare(topic, type_name, None)
                    if type(message) is not bytes:
                        message = self._encode(type_name, message, info['definition'])
                    log_time_ns = int(log_time_ns)
                    publish = log_time_ns if publish_time_ns is None else int(publish_time_ns)
                    file = self._file
                    if self.max_size or self.max_duration_ns:
                        self._rotate_if_due(log_time_ns, len(message))
                        file = self._file
                    channel = file.channels.get(topic)
                    if channel is None:
                        channel = self._channel(topic, info)
                    file.add_message(channel, log_time_ns, message, publish)
                    file.pending_bytes += len(message) + _MESSAGE_OVERHEAD
                    file.message_count += 1
                    if file.start_ns is None or log_time_ns < file.start_ns:
                        file.start_ns = log_time_ns
                    if file.end_ns is None or log_time_ns > file.end_ns:
                        file.end_ns = log_time_ns
                    info['message_count'] += 1
                    count += 1
                if time.monotonic() - self._last_flush >= self.flush_period:
                    self._flush()
            except OSError as err:
                self._fail(err)
            return count

    def _rotate_if_due(self, log_time_ns: int, size: int) -> None:
        file = self._file
        if file.message_count == 0:
            return
        if (self.max_size and file.size(len(self._topics)) + size > self.max_size) or (
                self.max_duration_ns and log_time_ns - file.start_ns >= self.max_duration_ns):
            self._finish_file()
            self._open_file()
            self._write_metadata_yaml()

    def _flush(self) -> None:
        file = self._file
        file.writer.flush()         # closes the chunk and flushes the stream
        if self.fsync:
            os.fsync(file.stream.fileno())
        file.pending_bytes = 0
        self._last_flush = time.monotonic()

    def flush(self) -> None:
        """Close the open chunk and push it to the disk now."""
        with self._lock:
            if self.failed is None and not self.closed:
                try:
                    self._flush()
                except OSError as err:
                    self._fail(err)

    def flush_if_due(self) -> None:
        """Flush when the last flush is ``flush_period`` old (call it when idle)."""
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def _fail(self, err: OSError) -> None:
        self.failed = LogError(f'{self._file.path if self._file else self.path}: '
                               f'{err.strerror or err}')
        self.failed.errno = err.errno
        raise self.failed from err

    def close(self) -> None:
        """Finish the file and write ``metadata.yaml`` (idempotent; after a failure too)."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            error = None
            if self._file is not None:
                try:
                    self._finish_file()
                except OSError as err:
                    error = err
            try:
                self._write_metadata_yaml()
            except OSError as err:
                error = error or err
            if error is not None and self.failed is None:
                self.failed = LogError(f'{self.path}: {error.strerror or error}')
                raise self.failed from error

    # state -------------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages written so far (all files)."""
        return sum(t['message_count'] for t in self._topics.values())

    @property
    def files(self) -> list:
        """Paths of the bag's MCAP files so far."""
        return [f.path for f in self._files]

    def topic_counts(self) -> dict:
        """Return topic -> messages written."""
        with self._lock:
            return {name: t['message_count'] for name, t in self._topics.items()}

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
