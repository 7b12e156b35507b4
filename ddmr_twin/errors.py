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

"""Exceptions of ddmr_twin: one hierarchy, so callers can catch at their boundary."""


class DdmrError(Exception):
    """Base class of every error raised by ddmr_twin."""


class ConfigError(DdmrError, ValueError):
    """A robot or node parameter is missing, unknown, of the wrong type or out of range."""


class ModelError(DdmrError):
    """The dynamics model cannot evaluate the requested case (e.g. a singular mass matrix)."""


class HardwareError(DdmrError):
    """A drive or bus fault: the robot is put in a safe state and the fault is reported."""


class LogError(DdmrError):
    """Recording or reading a log (MCAP) failed."""


class CalibrationError(DdmrError):
    """Model calibration from logged data failed or is ill-posed."""
