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

"""Digital twin of a differential-drive mobile robot with casters on sloped ground."""

import os as _os
import sys as _sys

# the release (package.xml <version>, setup.py version); parallel workers must match it
__version__ = '0.1.0'


def _use_interpreter_prefix() -> None:
    """
    Put the interpreter's prefix on ``AMENT_PREFIX_PATH`` where it holds an ament index.

    The PyPI ROS 2 wheels install the ament index and the ``.msg`` files under
    ``sys.prefix/share`` (a venv), where rclpy (its RMW implementation) and the message
    definitions of the recorder are looked up through ``AMENT_PREFIX_PATH``. So that
    ``pip install`` plus ``python -m ddmr_twin ...`` works without exporting it, the prefix
    is appended when it has ``share/ament_index`` and the variable does not name it. A
    sourced ROS installation keeps its place in front; on a robot's ``/opt/ros`` set-up
    (``/usr/share`` holds no ament index) nothing changes.
    """
    index = _os.path.join(_sys.prefix, 'share', 'ament_index')
    if not _os.path.isdir(index):
        return
    current = [p for p in _os.environ.get('AMENT_PREFIX_PATH', '').split(_os.pathsep) if p]
    prefix = _os.path.realpath(_sys.prefix)
    if any(_os.path.realpath(p) == prefix for p in current):
        return
    _os.environ['AMENT_PREFIX_PATH'] = _os.pathsep.join(current + [_sys.prefix])


_use_interpreter_prefix()
