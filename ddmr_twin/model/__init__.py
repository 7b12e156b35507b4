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
The DDMR dynamics model of the thesis (Chapter 3, validated set-ups of Chapter 4).

Pure numpy, compiled with numba where it is installed; never imports ROS or CAN.

The names below are imported on first use (PEP 562 module ``__getattr__``), not when the
package is: the CAN backend uses the motor law (:mod:`ddmr_twin.model.motor`) and must not
load the integrator.
"""

from __future__ import annotations

import importlib

# public name -> the submodule that defines it
_EXPORTS = {
    'RIG_CONFIGURATIONS': 'caster_rig', 'RIG_SPEEDS': 'caster_rig', 'RigResult': 'caster_rig',
    'RigTire': 'caster_rig', 'simulate_caster_rig': 'caster_rig',
    'channel_index': 'channels', 'CHANNELS': 'channels',
    'BatchResult': 'forward', 'DEFAULT_DT': 'forward', 'dynamics': 'forward',
    'ForwardModel': 'forward', 'initial_state': 'forward', 'METHODS': 'forward',
    'outputs': 'forward', 'simulate': 'forward', 'simulate_batch': 'forward',
    'inverse_dynamics': 'inverse', 'inverse_summary_batch': 'inverse',
    'InverseDynamicsTracker': 'inverse',
    'MotorModel': 'motor', 'traction_margin': 'motor',
    'pack': 'parameters', 'pack_many': 'parameters',
    'FiguresOfMerit': 'results', 'InverseResult': 'results', 'Samples': 'results',
    'SimulationResult': 'results', 'StateSeries': 'results', 'VehicleState': 'results',
    'constant_motion': 'trajectories', 'Motion': 'trajectories', 's_path': 'trajectories',
    'spin': 'trajectories', 'study_trajectory': 'trajectories', 'TRAJECTORIES': 'trajectories',
}

__all__ = [
    'BatchResult', 'CHANNELS', 'channel_index', 'constant_motion', 'DEFAULT_DT', 'dynamics',
    'FiguresOfMerit', 'ForwardModel', 'initial_state', 'inverse_dynamics',
    'inverse_summary_batch', 'InverseDynamicsTracker', 'InverseResult', 'METHODS', 'Motion',
    'MotorModel', 'outputs', 'pack', 'pack_many', 'RIG_CONFIGURATIONS', 'RIG_SPEEDS',
    'RigResult', 'RigTire', 's_path', 'Samples', 'simulate', 'simulate_batch',
    'simulate_caster_rig', 'SimulationResult', 'spin', 'StateSeries', 'study_trajectory',
    'traction_margin', 'TRAJECTORIES', 'VehicleState',
]


def __getattr__(name: str):
    """Import the submodule defining ``name`` on first access (PEP 562)."""
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}') from None
    value = getattr(importlib.import_module(f'{__name__}.{module}'), name)
    globals()[name] = value         # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    """List the lazily imported names too."""
    return sorted(set(globals()) | set(_EXPORTS))
