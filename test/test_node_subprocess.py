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
The node as a subprocess started the way a user starts it, and its interface vs its reference.

The reference is docs/NODE_REFERENCE.md.

``python -m ddmr_twin node --ros-args --params-file config/<robot>.yaml``.
"""

import time

from nav_msgs.msg import Odometry
import pytest

from node_harness import REPO, STARTUP_TIMEOUT  # noqa: I100

from ddmr_twin.ros import interface  # noqa: I100


def test_user_command_drives_the_robot_and_matches_the_topic_table(ros, node_process):
    # Namespaced, as for one of several robots: relative topic names follow the namespace,
    # and the graph query below cannot pick up an in-process node of an earlier test (DDS
    # keeps announcing a destroyed in-process participant for a while).
    from geometry_msgs.msg import TwistStamped
    namespace = '/robot_under_test'
    # publish_limited_velocity: ~/cmd_vel_out is in the table, published only on request
    process = node_process('--params-file', str(REPO / 'config' / 'archie_junior.yaml'),
                           '-r', f'__ns:={namespace}', '-p', 'publish_limited_velocity:=true')
    node = ros.client
    odom = ros.subscribe(f'{namespace}/odom', Odometry, 10)
    publisher = node.create_publisher(TwistStamped, f'{namespace}/cmd_vel', 10)
    assert ros.spin_until(lambda: odom, STARTUP_TIMEOUT, step=0.1), \
        'no odom from the node: ' + process.stderr_text()
    end = time.monotonic() + 4.0
    while time.monotonic() < end:
        command = TwistStamped()
        command.header.stamp = node.get_clock().now().to_msg()
        command.twist.linear.x = 0.3
        publisher.publish(command)
        ros.executor.spin_once(timeout_sec=0.05)
    assert odom[-1].pose.pose.position.x > 0.05       # archie: 0.1 m/s^2 from the YAML
    assert odom[-1].twist.twist.linear.x > 0.1
    live = {}
    expected_count = sum(1 for t in interface.TOPICS
                         if t.direction == 'pub' and t.name not in ('/tf', '/clock')
                         and not t.hardware_only)
    for _ in range(100):    # the graph of another process arrives by discovery
        live = dict(node.get_publisher_names_and_types_by_node('ddmr_twin', namespace))
        if len(live) >= expected_count:
            break
        ros.executor.spin_once(timeout_sec=0.1)
    subscribed = dict(node.get_subscriber_names_and_types_by_node('ddmr_twin', namespace))
    expected = {}
    for topic in interface.TOPICS:
        name = topic.name.replace('~', f'{namespace}/ddmr_twin')
        name = name if name.startswith('/') else f'{namespace}/{name}'
        if topic.name in ('/tf', '/clock') or topic.hardware_only:
            continue        # tf2_ros is not installed here; /clock: sim.publish_clock
        expected[name] = (topic.direction, topic.type)
    published = {n: t for n, t in live.items()
                 if n not in ('/rosout', '/parameter_events',
                              f'{namespace}/ddmr_twin/transition_event')}
    assert {n for n, (d, _) in expected.items() if d == 'pub'} == set(published)
    for name, (direction, kind) in expected.items():
        types = published.get(name) if direction == 'pub' else subscribed.get(name)
        assert types == [kind], name
    code, _, err = process.finish()
    assert code == 0, err


def test_node_reference_tables_are_generated_from_the_interface():
    text = (REPO / interface.TABLE_FILE).read_text(encoding='utf-8')
    assert interface.render_document(text) == text, \
        f'{interface.TABLE_FILE} is out of date: python -m ddmr_twin.ros.interface --write'
    for topic in interface.TOPICS:
        assert f'`{topic.name}`' in text
    for name in interface.GENERATED:           # every table, each in one place only
        assert text.count(f'<!-- BEGIN {name} -->') == 1, name
        for other in [REPO / 'README.md', *(REPO / 'docs').glob('*.md')]:
            if other != REPO / interface.TABLE_FILE:
                assert f'<!-- BEGIN {name} -->' not in other.read_text(encoding='utf-8'), other


BAD_FILES = {
    'robot.body.mass': ('robot:\n  body:\n    mass: -5.0\n', 'robot.body.mass'),
    'cmd_vel_timeout': ('cmd_vel_timeout: -1.0\n', 'cmd_vel_timeout'),
    'linear.x.max_acceleration': ('linear:\n  x:\n    max_acceleration: -2.0\n',
                                  'linear.x.max_acceleration'),
    'mode': ('mode: warp\n', "mode = 'warp'"),
    'can.left.direction': ('can:\n  left:\n    direction: 2\n', 'can.left.direction = 2'),
}


@pytest.mark.parametrize('case', sorted(BAD_FILES))
def test_invalid_parameter_files_fail_clearly(tmp_path, case, node_process):
    import yaml
    document = yaml.safe_load((REPO / 'config' / 'nico_bot.yaml').read_text())
    parameters = document['/**']['ros__parameters']
    change, expected = BAD_FILES[case]

    def merge(into, update):
        for key, value in update.items():
            if isinstance(value, dict):
                merge(into.setdefault(key, {}), value)
            else:
                into[key] = value
    merge(parameters, yaml.safe_load(change))
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(document))
    process = node_process('--params-file', str(path))
    process.wait(timeout=STARTUP_TIMEOUT)
    code, _, err = process.finish()
    assert code != 0
    assert expected in err, err
