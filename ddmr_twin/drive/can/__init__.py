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
Hardware mode over CAN: codecs, the transport, the drive's parts, and a robot emulator.

* :mod:`~ddmr_twin.drive.can.codec`: the codec interface and the typed feedback;
  :mod:`~ddmr_twin.drive.can.odrive` (ODrive CAN Simple 0.6 / 0.5) and
  :mod:`~ddmr_twin.drive.can.dbc` (any DBC, cantools) implement it, imported lazily by
  :func:`~ddmr_twin.drive.can.factory.create_codec`; :mod:`~ddmr_twin.drive.can.settings`
  (the ``can.*`` settings) and :mod:`~ddmr_twin.drive.can.units` (motor revolutions, the
  motor law at the wheel).
* :mod:`~ddmr_twin.drive.can.transport`: the bus and its reader thread.
* The parts of :class:`ddmr_twin.drive.hardware.CanDrive` (which wires them behind
  ``DriveInterface``), each free of threads, clocks and buses:
  :mod:`~ddmr_twin.drive.can.feedback` (the feedback store, the wheel states),
  :mod:`~ddmr_twin.drive.can.polling` (the RTR poll scheduler),
  :mod:`~ddmr_twin.drive.can.arming` (the arming state machine),
  :mod:`~ddmr_twin.drive.can.faults` (fault records, the recovery policy),
  :mod:`~ddmr_twin.drive.can.limits` (the release ramp, Set_Limits) and
  :mod:`~ddmr_twin.drive.can.motor_diagnostics` (``/diagnostics``, ``~/motor_status``).
* :mod:`~ddmr_twin.drive.can.emulator`: a simulated robot answering on the bus;
  :mod:`~ddmr_twin.drive.can.emulator_cli` its command line (``can-emulator``).

Nothing here imports rclpy; only the emulator imports the model (through the sim drive).
"""
