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
ROS-facing tables of the twin node: its parameters and its topics, as plain data.

The node declares and publishes from these tables, the tables of docs/NODE_REFERENCE.md are
generated from them (``python -m ddmr_twin.ros.interface --write``),
``python -m ddmr_twin node --help`` prints the parameters, and a test checks the live node
against them.
"""
