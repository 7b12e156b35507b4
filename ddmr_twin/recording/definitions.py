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
Message definitions and type hashes, found as rosbag2 finds them (no rclpy needed).

rosbag2 (``LocalMessageDefinitionSource``) stores as the MCAP schema of a topic the text of
its ``.msg`` file from ``share/<package>/msg/`` of the ament index, followed by every
dependency, depth first in sorted order, each once, after a line of 80 ``=`` and a line
``MSG: <name as written in the field>``. :func:`message_definition` rebuilds that text.

The type description hash (``RIHS01_...``, REP-2011) is read from the ``<Type>.json`` that
rosidl installs beside the ``.msg``; for ``can_msgs/msg/Frame``, whose package need not be
installed, it is computed from the embedded description the way rosidl computes it.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import os
from pathlib import Path
import re

from ddmr_twin.errors import LogError

CAN_FRAME = 'can_msgs/msg/Frame'

# can_msgs/msg/Frame as the ros2_socketcan stack defines it (package can_msgs of ros_canopen,
# used by ros2_socketcan's sender and receiver): one classic CAN frame.
CAN_FRAME_MSG = """std_msgs/Header header
uint32 id
bool is_rtr
bool is_extended
bool is_error
uint8 dlc
uint8[8] data
"""

TF_MESSAGE = 'tf2_msgs/msg/TFMessage'
# tf2_msgs/msg/TFMessage (what /tf carries), for machines without tf2_msgs
TF_MESSAGE_MSG = 'geometry_msgs/TransformStamped[] transforms\n'

_SEPARATOR = '=' * 80 + '\n'
_TYPE_NAME = re.compile(r'^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$')
# the field-type pattern of rosbag2's definition source, applied to the whole file
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'))
_EMBEDDED = {CAN_FRAME: CAN_FRAME_MSG, TF_MESSAGE: TF_MESSAGE_MSG}


def _prefixes() -> list:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return prefixes


def _share_file(package: str, name: str, extension: str) -> Path | None:
    for prefix in _prefixes():
        path = Path(prefix, 'share', package, 'msg', name + extension)
        if path.is_file():
            return path
    return None


def _split(type_name: str) -> tuple:
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise LogError(f'{type_name!r}: not a message type name (package/msg/Type)')
    return match.group(1), match.group(2)


@functools.lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    package, name = _split(type_name)
    path = _share_file(package, name, '.msg')
    if path is not None:
        return path.read_text(encoding='utf-8')
    embedded = _EMBEDDED.get(f'{package}/msg/{name}')
    if embedded is not None:
        return embedded
    raise LogError(f'{type_name}: no {package}/msg/{name}.msg in the ament index '
                   '(AMENT_PREFIX_PATH)')


def _dependencies(text: str, package: str) -> list:
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Return the ``ros2msg`` schema text of ``type_name`` as ``ros2 bag record`` writes it."""
    seen: set = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise LogError(f'{type_name}: message definitions nest too deep')
        text = _msg_text(name)
        package = _split(name)[0]
        for dependency in _dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                text += '\n' + _SEPARATOR + f'MSG: {dependency}\n' + append(dependency,
                                                                            depth - 1)
        return text
    return append(type_name, 50)


# rosidl's field type ids (type_description_interfaces/msg/FieldType)
_TYPE_IDS = {'nested': 1, 'uint8': 3, 'uint32': 7, 'bool': 15, 'int32': 6, 'string': 17}
_ARRAY_OFFSET = 48
_UNBOUNDED_SEQUENCE_OFFSET = 144


def _field(name: str, kind: str, capacity: int = 0, nested: str = '',
           sequence: bool = False) -> dict:
    type_id = _TYPE_IDS[kind] + (_ARRAY_OFFSET if capacity else 0) + (
        _UNBOUNDED_SEQUENCE_OFFSET if sequence else 0)
    return {'name': name, 'type': {'type_id': type_id, 'capacity': capacity,
                                   'string_capacity': 0, 'nested_type_name': nested},
            'default_value': ''}


def _can_frame_description() -> dict:
    header = _type_description('std_msgs/msg/Header')
    return {
        'type_description': {'type_name': CAN_FRAME, 'fields': [
            _field('header', 'nested', nested='std_msgs/msg/Header'),
            _field('id', 'uint32'), _field('is_rtr', 'bool'), _field('is_extended', 'bool'),
            _field('is_error', 'bool'), _field('dlc', 'uint8'),
            _field('data', 'uint8', capacity=8)]},
        'referenced_type_descriptions': sorted(
            [header['type_description'], *header['referenced_type_descriptions']],
            key=lambda d: d['type_name']),
    }


def _tf_message_description() -> dict:
    transform = _type_description('geometry_msgs/msg/TransformStamped')
    return {
        'type_description': {'type_name': TF_MESSAGE, 'fields': [
            _field('transforms', 'nested', nested='geometry_msgs/msg/TransformStamped',
                   sequence=True)]},
        'referenced_type_descriptions': sorted(
            [transform['type_description'], *transform['referenced_type_descriptions']],
            key=lambda d: d['type_name']),
    }


def _header_description() -> dict:
    time = {'type_name': 'builtin_interfaces/msg/Time', 'fields': [
        _field('sec', 'int32'), _field('nanosec', 'uint32')]}
    return {'type_description': {'type_name': 'std_msgs/msg/Header', 'fields': [
        _field('stamp', 'nested', nested='builtin_interfaces/msg/Time'),
        _field('frame_id', 'string')]}, 'referenced_type_descriptions': [time]}


@functools.lru_cache(maxsize=None)
def _type_json(type_name: str) -> dict | None:
    package, name = _split(type_name)
    path = _share_file(package, name, '.json')
    if path is None:
        return None
    try:
        return json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None


def _type_description(type_name: str) -> dict:
    document = _type_json(type_name)
    if document is not None:
        return document['type_description_msg']
    if type_name == 'std_msgs/msg/Header':
        return _header_description()
    if type_name == CAN_FRAME:
        return _can_frame_description()
    if type_name == TF_MESSAGE:
        return _tf_message_description()
    raise LogError(f'{type_name}: no type description in the ament index')


def type_hash_of_description(description: dict) -> str:
    """Return the REP-2011 hash ``RIHS01_<sha256>`` of a type description (rosidl's rule)."""
    hashable = copy.deepcopy(description)
    for item in (hashable['type_description'], *hashable['referenced_type_descriptions']):
        for field in item['fields']:
            field.pop('default_value', None)
    text = json.dumps(hashable, skipkeys=False, ensure_ascii=True, check_circular=True,
                      allow_nan=False, indent=None, separators=(', ', ': '), sort_keys=False)
    return 'RIHS01_' + hashlib.sha256(text.encode('utf-8')).hexdigest()


@functools.lru_cache(maxsize=None)
def type_description_hash(type_name: str) -> str:
    """Return the type description hash of ``type_name`` ('' if it cannot be found)."""
    document = _type_json(type_name)
    if document is not None:
        for entry in document.get('type_hashes', ()):
            if entry.get('type_name') == type_name:
                return entry['hash_string']
    try:
        return type_hash_of_description(_type_description(type_name))
    except LogError:
        return ''
