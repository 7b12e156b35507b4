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
The private rclpy attributes the node uses (ddmr_twin.ros.rclpy_private), on this rclpy.

Each is checked for what the node relies on, on a real node of the installed rclpy: when a
release changes one, this fails and names it (rather than the node misbehaving quietly).
"""

from ddmr_twin.ros import rclpy_private
import pytest
import rclpy
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.parameter import Parameter


@pytest.fixture(scope='module')
def node():
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '-p', 'physics_rate:=5',
                                      '-p', 'robot.body.mass:=80.0'])
    lifecycle = LifecycleNode('rclpy_private_probe', context=context)
    try:
        yield lifecycle
    finally:
        lifecycle.destroy_node()
        context.try_shutdown()


def test_parameter_overrides_are_the_command_line_values_before_declaration(node):
    overrides = rclpy_private.parameter_overrides(node)
    assert isinstance(overrides['physics_rate'], Parameter)
    assert overrides['physics_rate'].value == 5
    assert overrides['robot.body.mass'].value == 80.0
    # the node coerces in place before declaring: the dict must be rclpy's own
    overrides['physics_rate'] = Parameter('physics_rate', Parameter.Type.DOUBLE, 5.0)
    assert node.declare_parameter('physics_rate', 1000.0).value == 5.0


def test_declared_parameters_list_every_declared_name(node):
    node.declare_parameter('robot.body.mass', 0.0)
    declared = rclpy_private.declared_parameters(node)
    assert declared['robot.body.mass'].value == 80.0
    assert 'use_sim_time' in declared
    assert 'not_declared' not in declared


def test_rclpy_implementation_has_the_wait_set_and_rcl_error():
    module = rclpy_private.rclpy_implementation()
    assert issubclass(module.RCLError, Exception)
    assert callable(module.WaitSet)


def test_lifecycle_change_state_service_and_state_label(node):
    service = rclpy_private.change_state_service(node)
    assert callable(service.callback)
    assert service.srv_name.endswith('/change_state')
    assert rclpy_private.lifecycle_state_label(node) == 'unconfigured'


def test_a_missing_attribute_fails_loudly():
    class NotANode:
        pass

    with pytest.raises(rclpy_private.RclpyPrivateApiError, match='_parameter_overrides'):
        rclpy_private.parameter_overrides(NotANode())
    with pytest.raises(rclpy_private.RclpyPrivateApiError, match='_parameters'):
        rclpy_private.declared_parameters(NotANode())
