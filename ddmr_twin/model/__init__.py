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
"""

from ddmr_twin.model.caster_rig import RIG_CONFIGURATIONS, RIG_SPEEDS, RigResult, RigTire, \
    simulate_caster_rig
from ddmr_twin.model.channels import channel_index, CHANNELS
from ddmr_twin.model.forward import BatchResult, DEFAULT_DT, dynamics, ForwardModel, \
    initial_state, METHODS, outputs, simulate, simulate_batch
from ddmr_twin.model.inverse import inverse_dynamics, inverse_summary_batch, \
    InverseDynamicsTracker
from ddmr_twin.model.motor import MotorModel, traction_margin
from ddmr_twin.model.parameters import pack, pack_many
from ddmr_twin.model.results import FiguresOfMerit, InverseResult, Samples, \
    SimulationResult, StateSeries, VehicleState
from ddmr_twin.model.trajectories import constant_motion, Motion, s_path, spin, \
    study_trajectory, TRAJECTORIES

__all__ = [
    'BatchResult', 'CHANNELS', 'channel_index', 'constant_motion', 'DEFAULT_DT', 'dynamics',
    'FiguresOfMerit', 'ForwardModel', 'initial_state', 'inverse_dynamics',
    'inverse_summary_batch', 'InverseDynamicsTracker', 'InverseResult', 'METHODS', 'Motion',
    'MotorModel', 'outputs', 'pack', 'pack_many', 'RIG_CONFIGURATIONS', 'RIG_SPEEDS',
    'RigResult', 'RigTire', 's_path', 'Samples', 'simulate', 'simulate_batch',
    'simulate_caster_rig', 'SimulationResult', 'spin', 'StateSeries', 'study_trajectory',
    'traction_margin', 'TRAJECTORIES', 'VehicleState',
]
