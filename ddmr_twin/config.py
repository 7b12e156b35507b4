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
Typed, frozen and validated robot parameters, and their YAML files.

Frames follow REP-103: ``base_link`` at point A (the midpoint between the drive wheels),
x forward, y left, z up. The thesis symbols are given beside each field; the thesis measures
the lateral COM offset ``L1`` to the *right*, so ``com_y = -L1``.

One YAML file per robot lives in ``config/``. It is a valid ROS 2 ``--params-file``::

    /**:
      ros__parameters:
        robot:
          name: archie_junior
          body: {mass: 1042.0, ...}
          ...

The offline tools read the ``robot`` mapping of the same file. Every value is in SI units
(angles in radians, pressures in pascal).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
import math
import os
from pathlib import Path
import sys
from typing import Any, ClassVar, Mapping

from ddmr_twin.errors import ConfigError

__all__ = [
    'BodyParameters', 'DriveWheelParameters', 'CasterParameters', 'MotorParameters',
    'TerrainParameters', 'ModelOptions', 'RobotParameters', 'load_robot', 'robot_from_mapping',
    'robot_to_mapping', 'config_directory', 'available_robots', 'parameter_range',
]


def _require(key: str, value: float, low: float, high: float,
             low_open: bool = False, high_open: bool = False) -> None:
    """Raise ConfigError naming ``key`` unless ``value`` is finite and within the range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{key} = {value!r}: expected a number')
    if not math.isfinite(value):
        raise ConfigError(f'{key} = {value!r}: must be finite')
    too_low = value <= low if low_open else value < low
    too_high = value >= high if high_open else value > high
    if too_low or too_high:
        left = '(' if low_open else '['
        right = ')' if high_open else ']'
        raise ConfigError(f'{key} = {value!r}: allowed range is {left}{low}, {high}{right}')


def _validate_numbers(group: Any, prefix: str, ranges: Mapping[str, tuple]) -> None:
    for name, limits in ranges.items():
        _require(f'{prefix}.{name}', getattr(group, name), *limits)


_INF = math.inf


@dataclass(frozen=True)
class BodyParameters:
    """Mass properties of the whole vehicle (chassis, payload, wheels)."""

    mass: float                 # M_G [kg]
    yaw_inertia: float          # I_G [kg m^2], about the vertical axis through G
    com_x: float                # d1 [m], G ahead of A
    com_y: float = 0.0          # -L1 [m], G left of A (thesis L1 is to the right)
    com_height: float = 0.5     # h1 [m], G above the ground

    #: valid ranges of the numeric fields: name -> (low, high[, low_open[, high_open]])
    RANGES: ClassVar[dict] = {
        'mass': (0.0, 1.0e5, True),
        'yaw_inertia': (0.0, 1.0e6, True),
        'com_x': (-100.0, 100.0),
        'com_y': (-100.0, 100.0),
        'com_height': (0.0, 100.0),
    }

    def __post_init__(self) -> None:
        _validate_numbers(self, 'robot.body', self.RANGES)


@dataclass(frozen=True)
class DriveWheelParameters:
    """The two driven wheels (W1 left, W2 right)."""

    radius: float                       # r1 [m]
    track_width: float                  # 2 L2 [m]
    inertia: float                      # I_W [kg m^2], one wheel about its axle
    rolling_resistance_left: float      # k1 of W1 [-]
    rolling_resistance_right: float     # k1 of W2 [-]
    tire_pressure: float                # p [Pa]
    friction_coefficient: float         # mu at zero speed [-], scaled by (3.50)
    scrub_torque_scale: float = 1.0     # calibration of M1, M2 (3.60)/(3.61); 0 = no contact patch

    #: valid ranges of the numeric fields: name -> (low, high[, low_open[, high_open]])
    RANGES: ClassVar[dict] = {
        'radius': (0.0, 10.0, True),
        'track_width': (0.0, 50.0, True),
        'inertia': (0.0, 1.0e4),
        'rolling_resistance_left': (0.0, 1.0, False, True),
        'rolling_resistance_right': (0.0, 1.0, False, True),
        'tire_pressure': (0.0, 1.0e8, True),
        'friction_coefficient': (0.0, 3.0, True),
        'scrub_torque_scale': (0.0, 10.0),
    }

    def __post_init__(self) -> None:
        _validate_numbers(self, 'robot.drive_wheels', self.RANGES)

    @property
    def half_track(self) -> float:
        """L2 [m]: lateral distance from A to each drive wheel."""
        return 0.5 * self.track_width


@dataclass(frozen=True)
class CasterParameters:
    """The two free swivel casters (C1 left, C2 right), ahead of the drive axle."""

    wheel_base: float                   # d3 [m], drive axle to caster king pins
    track_width: float                  # 2 L3 [m], between the king pins
    trail: float                        # d4 [m], king pin to contact point
    rolling_resistance: float           # k2 [-]
    tire_pressure: float                # p [Pa]
    friction_coefficient: float         # mu at zero speed [-], scaled by (3.50)
    relaxation_angle: float = math.radians(14.5)  # theta_F11,12max [rad] of (4.2); 0 = off
    scrub_torque_scale: float = 1.0     # calibration of tau3, tau4 (3.44)/(3.48)
    enabled: bool = True                # False: caster forces F9..F16 are zero (Sec. 4.2.1)
    wheel_radius: float = 0.0           # caster wheel radius [m] (URDF, joint_states only;
    #                                     0: 0.4 r1, an ASSUMPTION: the thesis gives none)

    #: valid ranges of the numeric fields: name -> (low, high[, low_open[, high_open]])
    RANGES: ClassVar[dict] = {
        'wheel_base': (0.0, 100.0, True),
        'track_width': (0.0, 50.0, True),
        'trail': (0.0, 10.0, True),
        'wheel_radius': (0.0, 10.0),
        'rolling_resistance': (0.0, 1.0, False, True),
        'tire_pressure': (0.0, 1.0e8, True),
        'friction_coefficient': (0.0, 3.0, True),
        'relaxation_angle': (0.0, math.pi / 2),
        'scrub_torque_scale': (0.0, 10.0),
    }

    def __post_init__(self) -> None:
        _validate_numbers(self, 'robot.casters', self.RANGES)
        if not isinstance(self.enabled, bool):
            raise ConfigError(f'robot.casters.enabled = {self.enabled!r}: expected true or false')

    @property
    def half_track(self) -> float:
        """L3 [m]: lateral distance from the centre line to each king pin."""
        return 0.5 * self.track_width


@dataclass(frozen=True)
class MotorParameters:
    """
    One drive motor and its gearbox (both sides alike but for the no-load current).

    Wheel torque from current, motoring:
    ``tau_w = eta * G * k_t * (I - I0 sgn(I))``; regenerating, ``/ eta`` instead of ``* eta``.
    Torque limits are at the motor shaft; ``wheel_*`` properties give them at the wheel.
    """

    torque_constant: float              # k_t [N m / A]
    gear_ratio: float                   # G [-], motor turns per wheel turn
    drivetrain_efficiency: float        # eta [-], motor shaft to wheel
    nominal_torque: float               # continuous motor torque [N m]
    peak_torque: float                  # maximum motor torque [N m]
    no_load_current_left: float = 0.0   # I0 [A], current drawn with no load (Sec. 4.3.1.1)
    no_load_current_right: float = 0.0  # I0 [A]
    winding_resistance: float = 0.0     # R [ohm], copper loss I^2 R in electrical power

    #: valid ranges of the numeric fields: name -> (low, high[, low_open[, high_open]])
    RANGES: ClassVar[dict] = {
        'torque_constant': (0.0, 100.0, True),
        'gear_ratio': (0.0, 1.0e4, True),
        'drivetrain_efficiency': (0.0, 1.0, True),
        'nominal_torque': (0.0, 1.0e5, True),
        'peak_torque': (0.0, 1.0e5, True),
        'no_load_current_left': (0.0, 1.0e3),
        'no_load_current_right': (0.0, 1.0e3),
        'winding_resistance': (0.0, 1.0e3),
    }

    def __post_init__(self) -> None:
        _validate_numbers(self, 'robot.motor', self.RANGES)
        if self.peak_torque < self.nominal_torque:
            raise ConfigError(
                f'robot.motor.peak_torque = {self.peak_torque!r}: allowed range is '
                f'[{self.nominal_torque}, 1e5] (at least robot.motor.nominal_torque)')

    @property
    def wheel_nominal_torque(self) -> float:
        """Continuous torque available at the wheel [N m]."""
        return self.nominal_torque * self.gear_ratio * self.drivetrain_efficiency

    @property
    def wheel_peak_torque(self) -> float:
        """Maximum torque available at the wheel [N m]."""
        return self.peak_torque * self.gear_ratio * self.drivetrain_efficiency


@dataclass(frozen=True)
class TerrainParameters:
    """The ground plane: the two-angle slope of (4.4)/(4.5)."""

    slope_primary: float = 0.0          # theta_2p [rad]; theta_1 = 90 deg drives straight up it
    slope_secondary: float = 0.0        # theta_2s [rad]; theta_1 = 0 drives straight up it
    gravity: float = 9.81               # g [m/s^2]

    #: valid ranges of the numeric fields: name -> (low, high[, low_open[, high_open]])
    RANGES: ClassVar[dict] = {
        'slope_primary': (-math.radians(45.0), math.radians(45.0)),
        'slope_secondary': (-math.radians(45.0), math.radians(45.0)),
        'gravity': (0.0, 100.0, True),
    }

    def __post_init__(self) -> None:
        _validate_numbers(self, 'robot.terrain', self.RANGES)


@dataclass(frozen=True)
class ModelOptions:
    """Numerical choices of the model that the thesis leaves open (see docs/MODEL.md)."""

    standstill_speed: float = 0.005     # [m/s] below it sgn() is linear (stiction regularisation)
    speed_dependent_friction: bool = True  # apply (3.50) to every tire
    load_passes: int = 2                # fixed-point passes of the loads <-> accelerations loop
    allow_com_outside_support: bool = False  # studies of extreme COM positions set this

    #: valid ranges of the numeric fields: name -> (low, high[, low_open[, high_open]])
    RANGES: ClassVar[dict] = {'standstill_speed': (0.0, 1.0, True)}

    def __post_init__(self) -> None:
        _validate_numbers(self, 'robot.model', self.RANGES)
        if isinstance(self.load_passes, bool) or not isinstance(self.load_passes, int) \
                or not 1 <= self.load_passes <= 20:
            raise ConfigError(
                f'robot.model.load_passes = {self.load_passes!r}: allowed range is [1, 20]')
        for name in ('speed_dependent_friction', 'allow_com_outside_support'):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(
                    f'robot.model.{name} = {getattr(self, name)!r}: expected true or false')


_GROUPS = {
    'body': BodyParameters,
    'drive_wheels': DriveWheelParameters,
    'casters': CasterParameters,
    'motor': MotorParameters,
    'terrain': TerrainParameters,
    'model': ModelOptions,
}


def parameter_range(key: str) -> tuple:
    """
    Return the valid range of a numeric robot parameter ``group.name`` (without ``robot.``).

    Returns ``(low, high, low_open, high_open)``; raises ConfigError for an unknown or
    non-numeric key. Cross-field limits (the COM inside the wheel polygon, peak torque at
    least the nominal torque) are checked when a robot is built, not here.
    """
    group, _, name = key.partition('.')
    cls = _GROUPS.get(group)
    if cls is None:
        raise ConfigError(f'robot.{key}: unknown parameter group {group!r} '
                          f'(known: {", ".join(_GROUPS)})')
    if name not in {f.name for f in fields(cls)}:
        raise ConfigError(f'robot.{key}: unknown parameter '
                          f'(known: {", ".join(f.name for f in fields(cls))})')
    if name not in cls.RANGES:
        raise ConfigError(f'robot.{key}: not a continuous numeric parameter')
    low, high, *flags = cls.RANGES[name]
    flags = list(flags) + [False] * (2 - len(flags))
    return float(low), float(high), bool(flags[0]), bool(flags[1])


@dataclass(frozen=True)
class RobotParameters:
    """Everything the model needs to know about one robot."""

    name: str
    body: BodyParameters
    drive_wheels: DriveWheelParameters
    casters: CasterParameters
    motor: MotorParameters
    terrain: TerrainParameters = field(default_factory=TerrainParameters)
    model: ModelOptions = field(default_factory=ModelOptions)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f'robot.name = {self.name!r}: expected a non-empty string')
        if not self.model.allow_com_outside_support:
            self._check_com_in_support()

    def _check_com_in_support(self) -> None:
        """G must lie inside the polygon of the four contact points (drive wheels, king pins)."""
        d1, d3 = self.body.com_x, self.casters.wheel_base
        if not 0.0 <= d1 <= d3:
            raise ConfigError(
                f'robot.body.com_x = {d1!r}: allowed range is [0, {d3}] '
                '(between the drive axle and the casters, robot.casters.wheel_base)')
        l2, l3 = self.drive_wheels.half_track, self.casters.half_track
        half_width = l2 + (l3 - l2) * d1 / d3
        if abs(self.body.com_y) > half_width:
            raise ConfigError(
                f'robot.body.com_y = {self.body.com_y!r}: allowed range is '
                f'[{-half_width:.6g}, {half_width:.6g}] '
                f'(inside the wheel polygon at com_x = {d1})')

    def replace(self, **changes: Any) -> 'RobotParameters':
        """
        Return a copy with dotted fields changed.

        Example: ``robot.replace(**{'casters.trail': 0.2})``. The copy is validated like a
        loaded robot.
        """
        groups = {g: getattr(self, g) for g in _GROUPS}
        top: dict = {}
        per_group: dict = {}
        for key, value in changes.items():
            group, _, name = key.partition('.')
            if not name:
                top[group] = value
            elif group in _GROUPS:
                per_group.setdefault(group, {})[name] = value
            else:
                raise ConfigError(f'robot.{key}: unknown parameter group {group!r}')
        for group, values in per_group.items():
            known = {f.name for f in fields(_GROUPS[group])}
            for name in values:
                if name not in known:
                    raise ConfigError(f'robot.{group}.{name}: unknown parameter')
            groups[group] = dataclasses.replace(groups[group], **values)
        return dataclasses.replace(self, **groups, **top)


def robot_from_mapping(data: Mapping[str, Any], source: str = '<mapping>') -> RobotParameters:
    """Build RobotParameters from the ``robot`` mapping of a YAML file; unknown keys fail."""
    if not isinstance(data, Mapping):
        raise ConfigError(f'{source}: robot: expected a mapping, got {type(data).__name__}')
    unknown = set(data) - set(_GROUPS) - {'name'}
    if unknown:
        raise ConfigError(f'{source}: robot.{sorted(unknown)[0]}: unknown parameter '
                          f'(known: name, {", ".join(_GROUPS)})')
    kwargs: dict = {'name': data.get('name')}
    for group, cls in _GROUPS.items():
        values = data.get(group, {})
        if group in ('body', 'drive_wheels', 'casters', 'motor') and group not in data:
            raise ConfigError(f'{source}: robot.{group}: missing parameter group')
        if not isinstance(values, Mapping):
            raise ConfigError(f'{source}: robot.{group}: expected a mapping')
        known = {f.name: f for f in fields(cls)}
        for key in values:
            if key not in known:
                raise ConfigError(f'{source}: robot.{group}.{key}: unknown parameter '
                                  f'(known: {", ".join(known)})')
        typed = {}
        for key, value in values.items():
            if known[key].type in ('float',) and isinstance(value, int) \
                    and not isinstance(value, bool):
                value = float(value)
            typed[key] = value
        missing = [f.name for f in fields(cls) if f.name not in typed
                   and f.default is dataclasses.MISSING
                   and f.default_factory is dataclasses.MISSING]
        if missing:
            raise ConfigError(f'{source}: robot.{group}: missing '
                              + ', '.join(f'robot.{group}.{m}' for m in missing))
        try:
            kwargs[group] = cls(**typed)
        except TypeError as err:
            raise ConfigError(f'{source}: robot.{group}: {err}') from err
        except ConfigError as err:
            raise ConfigError(f'{source}: {err}') from err
    try:
        return RobotParameters(**kwargs)
    except ConfigError as err:
        raise ConfigError(f'{source}: {err}') from err


def robot_to_mapping(robot: RobotParameters) -> dict:
    """Return the ``robot`` mapping that :func:`robot_from_mapping` reads back."""
    out: dict = {'name': robot.name}
    for group in _GROUPS:
        out[group] = dataclasses.asdict(getattr(robot, group))
    return out


def config_directory() -> Path:
    """Return the folder holding the robot YAML files (source tree or installed share)."""
    env = os.environ.get('DDMR_TWIN_CONFIG_DIR')
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parent.parent / 'config')
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('ddmr_twin')) / 'config')
    except Exception:  # noqa: B902 - ament index absent or package not installed
        pass
    candidates.append(Path(sys.prefix) / 'share' / 'ddmr_twin' / 'config')
    for candidate in candidates:
        if candidate.is_dir() and any(candidate.glob('*.yaml')):
            return candidate
    raise ConfigError('no robot configuration folder found; set DDMR_TWIN_CONFIG_DIR')


def available_robots() -> list:
    """Names of the robot YAML files shipped in ``config/``."""
    return sorted(p.stem for p in config_directory().glob('*.yaml')
                  if _robot_section(_read_yaml(p), str(p), required=False) is not None)


def _read_yaml(path: Path) -> Any:
    import yaml
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream)
    except OSError as err:
        raise ConfigError(f'{path}: cannot read: {err.strerror}') from err
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f'{path}:{mark.line + 1}:{mark.column + 1}' if mark is not None else str(path)
        problem = getattr(err, 'problem', None) or str(err)
        raise ConfigError(f'{where}: not valid YAML: {" ".join(str(problem).split())}') from err


def _robot_section(document: Any, source: str, required: bool = True) -> Any:
    """Find ``robot`` in a params file (``<node>: ros__parameters: robot:``) or at top level."""
    if isinstance(document, Mapping):
        if 'robot' in document:
            return document['robot']
        for value in document.values():
            if isinstance(value, Mapping) and isinstance(value.get('ros__parameters'), Mapping) \
                    and 'robot' in value['ros__parameters']:
                return value['ros__parameters']['robot']
    if required:
        raise ConfigError(f'{source}: no robot section (expected /**: ros__parameters: robot:)')
    return None


def load_robot(name_or_path: str | os.PathLike) -> RobotParameters:
    """
    Load a robot by name (a file in ``config/``) or by the path of a YAML file.

    Raises ConfigError naming the file, the key, the value and the allowed range.
    """
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = config_directory() / f'{name_or_path}.yaml'
        if not path.exists():
            raise ConfigError(f'robot {name_or_path!r}: no such robot; available: '
                              f'{", ".join(available_robots())}')
    elif not path.exists():
        raise ConfigError(f'{path}: no such file')
    return robot_from_mapping(_robot_section(_read_yaml(path), str(path)), str(path))
