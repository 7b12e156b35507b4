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

Lazy names: ``from ddmr_twin.model import ForwardModel`` imports only the submodule that
defines the name, on first use (a PEP 562 module ``__getattr__``), not the whole package:
the CAN backend and the hardware torque estimate use the motor law
(:mod:`ddmr_twin.model.motor`) and must not load the integrator and its compiled kernels.
To add a public name, add it to its submodule's row of ``_PUBLIC``; ``__all__`` follows.
"""

from __future__ import annotations

import importlib

# submodule -> the public names it defines
_PUBLIC = {
    'caster_rig': ('RIG_CONFIGURATIONS', 'RIG_SPEEDS', 'RigResult', 'RigTire',
                   'simulate_caster_rig'),
    'channels': ('channel_index', 'CHANNELS'),
    'forward': ('BatchResult', 'DEFAULT_DT', 'dynamics', 'ForwardModel', 'initial_state',
                'METHODS', 'outputs', 'simulate', 'simulate_batch'),
    'inverse': ('inverse_dynamics', 'inverse_summary_batch', 'InverseDynamicsTracker'),
    'motor': ('MotorModel', 'traction_margin'),
    'parameters': ('pack', 'pack_many'),
    'results': ('FiguresOfMerit', 'InverseResult', 'Samples', 'SimulationResult',
                'StateSeries', 'VehicleState'),
    'trajectories': ('constant_motion', 'Motion', 's_path', 'spin', 'study_trajectory',
                     'TRAJECTORIES'),
}
_SOURCE = {name: module for module, names in _PUBLIC.items() for name in names}
__all__ = sorted(_SOURCE, key=str.lower)


def __getattr__(name: str):
    """Import the submodule defining ``name`` on first access (PEP 562)."""
    try:
        module = _SOURCE[name]
    except KeyError:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}') from None
    value = getattr(importlib.import_module(f'{__name__}.{module}'), name)
    globals()[name] = value         # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    """List the lazily imported names too."""
    return sorted(set(globals()) | set(_SOURCE))
