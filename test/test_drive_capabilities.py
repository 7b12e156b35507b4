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

"""What the node asks a drive beyond the abstract methods: declared on DriveInterface."""

from ddmr_twin.drive.base import DriveInterface
from ddmr_twin.drive.hardware import CanDrive
from ddmr_twin.drive.sim import SimDrive


class MinimalDrive(DriveInterface):
    """Only the abstract methods: every capability is the interface's default."""

    def open(self):  # noqa: A003 - the interface's name
        pass

    def start(self):
        pass

    def stop(self):
        pass

    def close(self):
        pass

    def set_wheel_velocities(self, left, right, source_stamp_ns=0):
        pass

    def read(self):
        return None

    def timing(self):
        return None


def test_defaults_mean_not_this_drive():
    drive = MinimalDrive()
    assert not drive.provides_ground_truth and not drive.follows_node_clock
    assert not drive.has_motor_controllers and not drive.is_clock_source
    assert not drive.holding and drive.clock_skips == 0
    assert drive.take_notices() == [] and drive.motor_status() == []
    assert drive.set_controller(10.0, 1.0) is None and drive.set_terrain(0.1, 0.0) is None
    assert drive.add_frame_tap(print) is None
    assert drive.estop()[0] is False and drive.request_axis_state(0, 'idle')[0] is False


def test_sim_and_can_drives_declare_what_they_do():
    assert SimDrive.provides_ground_truth and SimDrive.follows_node_clock
    assert not SimDrive.has_motor_controllers
    assert CanDrive.has_motor_controllers and not CanDrive.follows_node_clock
    # each overrides what it has (the node never asks hasattr)
    for name in ('set_controller', 'set_terrain', 'is_clock_source', 'clock_skips'):
        assert getattr(SimDrive, name) is not getattr(DriveInterface, name), name
    for name in ('holding', 'take_notices', 'motor_status', 'add_frame_tap', 'estop',
                 'request_axis_state'):
        assert getattr(CanDrive, name) is not getattr(DriveInterface, name), name
