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
The ROS 2 side of the twin node (rclpy and messages); ``ddmr_twin.twin_node`` wires it.

What the room holds:

* tables as plain data: ``parameters`` (every parameter's spec, validated into
  ``NodeSettings``), ``diff_drive_controller`` (that controller's parameters in this node's
  terms), ``interface`` (topics, services, statuses; the generated tables of
  docs/NODE_REFERENCE.md: ``python -m ddmr_twin.ros.interface --write``);
* binding to rclpy: ``parameter_binding`` (declare, read back, run-time changes),
  ``rclpy_private`` (the private rclpy attributes used, one function each), ``lifecycle``
  (autostart, refused transitions, shutdown), ``entry`` (the command line, ``--help``,
  start-up errors);
* the node's input and output: ``node_io`` (publishers, the ``cmd_vel`` input, services and
  the periodic callbacks), ``subscription_thread`` (``cmd_vel`` on its own thread),
  ``cmd_vel`` (a WARN when a publisher cannot reach the node), ``messages`` (frames, and
  the messages filled from each estimate), ``hardware`` (drive options, the fault and
  e-stop services);
* live monitoring and recording: ``markers`` and ``force_arrows`` (``~/force_markers``),
  ``robot_description`` (the URDF), ``foxglove_server`` and ``foxglove_layout``, and
  ``recorder`` (MCAP bags, ``log.*``).
"""
