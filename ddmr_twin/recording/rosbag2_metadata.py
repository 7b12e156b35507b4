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
rosbag2's ``metadata.yaml`` (``rosbag2_bagfile_information``, version 9) and QoS profiles.

What ``ros2 bag info`` and ``ros2 bag reindex`` read besides the MCAP files: the bag's
files, topics with their offered QoS profiles (rosbag2's YAML form of each policy),
message counts, start and duration. Written atomically, so a crash leaves the old or the
new file.
"""

from __future__ import annotations

import os
from pathlib import Path

STORAGE_IDENTIFIER = 'mcap'
ROSBAG2_VERSION = 9
ROS_DISTRO = 'jazzy'
METADATA_FILE = 'metadata.yaml'
# RMW_DURATION_INFINITE as rosbag2 Jazzy writes it (sec, nsec)
INFINITE = {'sec': 9223372036, 'nsec': 854775807}


def qos_profile(depth: int = 10, reliability: str = 'reliable',
                durability: str = 'volatile', history: str = 'keep_last') -> dict:
    """Return one offered QoS profile in rosbag2's version-9 form (policies as strings)."""
    return {
        'history': history, 'depth': int(depth), 'reliability': reliability,
        'durability': durability, 'deadline': dict(INFINITE), 'lifespan': dict(INFINITE),
        'liveliness': 'automatic', 'liveliness_lease_duration': dict(INFINITE),
        'avoid_ros_namespace_conventions': False,
    }


def qos_from_rclpy(profile) -> dict:
    """Convert an ``rclpy.qos.QoSProfile`` into :func:`qos_profile`'s form."""
    def duration(value):
        nanoseconds = value.nanoseconds
        if nanoseconds <= 0 or nanoseconds >= 9223372036854775807:
            return dict(INFINITE)
        return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}
    names = {'history': profile.history, 'reliability': profile.reliability,
             'durability': profile.durability, 'liveliness': profile.liveliness}
    text = {key: value.name.lower() for key, value in names.items()}
    return {
        'history': text['history'], 'depth': int(profile.depth),
        'reliability': text['reliability'], 'durability': text['durability'],
        'deadline': duration(profile.deadline), 'lifespan': duration(profile.lifespan),
        'liveliness': text['liveliness'],
        'liveliness_lease_duration': duration(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def dump_yaml(data) -> str:
    """YAML in yaml-cpp's block style (sequences indented below their key)."""
    import yaml

    class Dumper(yaml.SafeDumper):

        def increase_indent(self, flow=False, indentless=False):
            return super().increase_indent(flow, False)
    return yaml.dump(data, Dumper=Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1000)


def bag_metadata(topics: list, files: list) -> dict:
    """
    Return ``rosbag2_bagfile_information`` (version 9) of a bag.

    ``topics``: dicts with name, type, offered_qos_profiles (list of dicts),
    type_description_hash, message_count. ``files``: dicts with path (relative), start_ns,
    end_ns, message_count (start_ns None when the file has no message).
    """
    starts = [f['start_ns'] for f in files if f['start_ns'] is not None]
    ends = [f['end_ns'] for f in files if f['end_ns'] is not None]
    start = min(starts) if starts else 0
    end = max(ends) if ends else start
    return {
        'version': ROSBAG2_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f['message_count'] for f in files),
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t['name'], 'type': t['type'], 'serialization_format': 'cdr',
                'offered_qos_profiles': t['offered_qos_profiles'],
                'type_description_hash': t['type_description_hash'],
            },
            'message_count': t['message_count'],
        } for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f['path'] for f in files],
        'files': [{
            'path': f['path'],
            'starting_time': {'nanoseconds_since_epoch': f['start_ns'] or 0},
            'duration': {'nanoseconds': (f['end_ns'] or 0) - (f['start_ns'] or 0)},
            'message_count': f['message_count'],
        } for f in files],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }


def write_metadata_yaml(bag_directory: Path, metadata: dict) -> None:
    """Write ``metadata.yaml`` atomically (a crash leaves the old or the new one)."""
    path = Path(bag_directory) / METADATA_FILE
    temporary = path.with_name(METADATA_FILE + '.tmp')
    with open(temporary, 'w', encoding='utf-8') as stream:
        stream.write(dump_yaml({'rosbag2_bagfile_information': metadata}))
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(temporary, path)


__all__ = ['bag_metadata', 'dump_yaml', 'METADATA_FILE', 'qos_from_rclpy', 'qos_profile',
           'write_metadata_yaml']
