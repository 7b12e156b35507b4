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
The node's parameters in rclpy: declared from the spec table, read back as settings.

:class:`ParameterBinding` declares every :data:`ddmr_twin.ros.parameters.PARAMETERS` entry
with its descriptor (type, range, read-only), declares the ``robot.*`` tree a parameter file
carries, remembers the first value rclpy refused (:attr:`ParameterBinding.declaration_error`:
the node stops at start-up with it), lists the names it does not know, and turns the
declared values (and proposed run-time changes) into validated
:class:`ddmr_twin.ros.parameters.NodeSettings`.
"""

from __future__ import annotations

import math
from typing import Callable

from ddmr_twin.errors import ConfigError
from ddmr_twin.parameter_spec import alternatives
from ddmr_twin.ros.entry import coerce_overrides, declaration_message, integers_as_floats
from ddmr_twin.ros.parameters import check_robot_geometry, NodeSettings, PARAMETER_INDEX, \
    PARAMETERS, settings_from_values, unknown_parameters
from ddmr_twin.ros.rclpy_private import declared_parameters, parameter_overrides
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, \
    SetParametersResult


def parameter_descriptor(spec) -> ParameterDescriptor:
    """Return the rclpy descriptor of a :class:`ddmr_twin.parameter_spec.ParameterSpec`."""
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    descriptor = ParameterDescriptor(description=text, read_only=spec.read_only,
                                     dynamic_typing=spec.any_type)
    if spec.choices:
        descriptor.additional_constraints = f'one of {alternatives(spec.choices)}'
    if isinstance(spec.default, int) and not isinstance(spec.default, bool) and \
            spec.low is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(spec.low),
                                                 to_value=int(spec.high), step=1)]
    elif spec.low is not None and not spec.nan_disables and spec.default is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    return descriptor


class ParameterBinding:
    """
    The parameters of one node (declared at construction, before any transition).

    Run-time changes are validated here; ``on_change(settings, sim_time)`` takes accepted
    ones (``sim_time``: the new ``use_sim_time``, or None when it is not among them).
    """

    def __init__(self, node, on_change: Callable[[NodeSettings, bool | None], None]) -> None:
        self.node = node
        self.on_change = on_change
        self.declaration_error: ConfigError | None = None   # the first value rclpy refused
        self.unknown: list = []     # names of the parameter file this node does not use
        overrides = parameter_overrides(node)
        coerce_overrides(overrides, PARAMETERS)
        for spec in PARAMETERS:
            default = math.nan if spec.default is None else spec.default
            self._declare(spec.name, default, parameter_descriptor(spec))
        for name in sorted(overrides):
            if name.startswith('robot.'):
                self._declare(name, overrides[name].value, ParameterDescriptor(
                    description='robot parameter (see config/*.yaml)', read_only=True,
                    dynamic_typing=True))
        # a diff_drive_controller file may carry what this node does not do: say so, once
        declared = declared_parameters(node)
        self.unknown = unknown_parameters(n for n in overrides if n not in declared)
        for name in self.unknown:
            node.get_logger().warning(f'parameter {name} is not used by this node (ignored)')
        node.add_pre_set_parameters_callback(integers_as_floats)   # 1 for 1.0 at run time
        node.add_on_set_parameters_callback(self._on_set_parameters)

    def _declare(self, name: str, default, descriptor: ParameterDescriptor) -> None:
        node = self.node
        try:
            node.declare_parameter(name, default, descriptor)
        except Exception as err:  # noqa: B902 - rclpy raises several exception types here
            overrides = parameter_overrides(node)
            value = overrides[name].value if name in overrides else default
            if self.declaration_error is None:
                self.declaration_error = ConfigError(declaration_message(
                    name, value, default, err, PARAMETER_INDEX.get(name)))
            node.declare_parameter(name, default, descriptor, ignore_override=True)

    def values(self, changes: dict | None = None) -> dict:
        """Return name -> value of every node parameter, with ``changes`` applied."""
        get = self.node.get_parameter
        values = {spec.name: get(spec.name).value for spec in PARAMETERS}
        values.update(changes or {})
        return values

    def settings(self, changes: dict | None = None) -> NodeSettings:
        """Validate the parameters (a refused declaration first); raise ConfigError."""
        if self.declaration_error is not None:
            raise self.declaration_error
        return settings_from_values(self.values(changes))

    def _on_set_parameters(self, parameters: list) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters}
        sim_time = changes.pop('use_sim_time', None)
        if sim_time is False and self.node.get_parameter('sim.publish_clock').value:
            return SetParametersResult(successful=False, reason='use_sim_time: the node '
                                       'publishes /clock (sim.publish_clock) and follows it')
        for name in changes:
            if name not in PARAMETER_INDEX and not name.startswith('robot.'):
                return SetParametersResult(successful=False, reason=f'{name}: unknown parameter')
        try:
            settings = settings_from_values(self.values(changes))
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.on_change(settings, sim_time if isinstance(sim_time, bool) else None)
        return SetParametersResult(successful=True)

    def robot(self, settings: NodeSettings):
        """Return the robot: the ``robot.*`` parameters, else ``robot_preset`` (checked)."""
        from ddmr_twin.config import load_robot, robot_from_mapping
        mapping = self.robot_mapping()
        robot = robot_from_mapping(mapping, source='parameter robot') if mapping is not None \
            else load_robot(settings.robot_preset)
        check_robot_geometry(settings, robot.drive_wheels.track_width,
                             robot.drive_wheels.radius)
        return robot

    def robot_mapping(self) -> dict | None:
        """Return the ``robot.*`` parameters as a robot section (None: there are none)."""
        mapping: dict = {}
        for name, parameter in declared_parameters(self.node).items():
            if not name.startswith('robot.'):
                continue
            keys = name.split('.')[1:]
            node = mapping
            for key in keys[:-1]:
                node = node.setdefault(key, {})
            node[keys[-1]] = parameter.value
        return mapping or None


__all__ = ['parameter_descriptor', 'ParameterBinding']
