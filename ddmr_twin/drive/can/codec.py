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
The small codec interface every CAN protocol implements, and the typed feedback it decodes.

A codec knows frame layouts and nothing else: no bus, no thread, no clock. The host side
(:class:`HostCodec`) turns feedback frames into :class:`EncoderFeedback`,
:class:`CurrentFeedback`, :class:`StatusFeedback` and :class:`BusFeedback`, and builds the
command frames (velocity set-point, activation, deactivation, clearing errors, RTR polls).
Units at this interface are the motor controller's: motor revolutions, revolutions per
second, amperes, volts. The drive converts to wheel angles with the gear ratio and the
mounting direction.

The feedback objects are slotted dataclasses, not frozen ones (several thousand are made per
second on the reader thread, and a frozen dataclass is three times slower to build): treat
them as read-only values.

``decode`` returns ``None`` for a frame that is not feedback (a command frame of this or
another host, an RTR request; on a shared bus they are normal) and raises
:class:`MalformedFrame` for a frame that claims to be feedback but cannot be (wrong length,
NaN/Inf payload) or that comes from a controller with an id the protocol does not define.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import ClassVar

from ddmr_twin.errors import HardwareError

#: feedback kinds a drive asks for (polls) and watches (timeouts)
ENCODER = 'encoder'
CURRENT = 'current'
STATUS = 'status'
BUS = 'bus'
TEMPERATURE = 'temperature'
ERROR = 'error'
ENDPOINT = 'endpoint'


class MalformedFrame(HardwareError):
    """A frame from a controller's id range that does not decode."""


class UnexpectedFrame(HardwareError):
    """A frame from a controller's id range with an id this protocol does not expect."""


@dataclass(slots=True)
class EncoderFeedback:
    """Encoder estimate of one motor."""

    kind: ClassVar[str] = ENCODER
    side: int                   # 0 left, 1 right
    position: float             # motor shaft [rev] (controller's positive direction)
    velocity: float             # [rev/s]


@dataclass(slots=True)
class CurrentFeedback:
    """Torque-producing (q-axis) motor current."""

    kind: ClassVar[str] = CURRENT
    side: int
    current: float              # Iq measured [A]
    setpoint: float = float('nan')  # Iq set-point [A] (NaN: not reported)


@dataclass(slots=True)
class StatusFeedback:
    """State and errors of one controller (ODrive heartbeat, a DBC status signal)."""

    kind: ClassVar[str] = STATUS
    side: int
    state: str                  # e.g. 'CLOSED_LOOP_CONTROL', 'IDLE', 'ENABLED'
    running: bool               # following velocity set-points
    errors: tuple = ()          # decoded error names (empty: none)
    error_code: int = 0         # the raw error bits / code


@dataclass(slots=True)
class TemperatureFeedback:
    """Temperatures of one controller (ODrive 0.6 Get_Temperature)."""

    kind: ClassVar[str] = TEMPERATURE
    side: int
    fet: float                  # [deg C]
    motor: float                # [deg C] (NaN: no thermistor)


@dataclass(slots=True)
class ErrorFeedback:
    """Active errors and why the axis last disarmed (ODrive 0.6 Get_Error)."""

    kind: ClassVar[str] = ERROR
    side: int
    active: tuple               # decoded names of the active errors
    disarm_reason: tuple        # decoded names of the errors that disarmed the axis


@dataclass(slots=True)
class EndpointFeedback:
    """An endpoint's value read with Read_Endpoint (ODrive 0.6 TxSdo)."""

    kind: ClassVar[str] = ENDPOINT
    side: int
    endpoint: int               # endpoint id
    value: bytes                # its 4 value bytes, little-endian as the endpoint's type


@dataclass(slots=True)
class BusFeedback:
    """DC bus of one controller."""

    kind: ClassVar[str] = BUS
    side: int
    voltage: float              # [V]
    current: float = float('nan')   # [A]


class HostCodec(abc.ABC):
    """Frames between the host and two motor controllers (side 0 left, 1 right)."""

    #: protocol name, as in ``can.protocol``
    name = ''
    #: the feedback kinds :meth:`decode` can produce, by kind: the drive polls the missing
    kinds = (ENCODER, CURRENT, STATUS, BUS)
    #: True when the controllers must be armed (and report it) before they follow set-points
    needs_activation = True

    @abc.abstractmethod
    def filters(self) -> list:
        """Return the receive filters of both controllers, in python-can's form."""

    @abc.abstractmethod
    def decode(self, message):
        """Decode one received frame into feedback (None: not feedback)."""

    @abc.abstractmethod
    def velocity_command(self, side: int, velocity: float, enable: bool = True):
        """
        Build the set-point frame: motor velocity [rev/s] in the controller's sense.

        ``enable`` False: the motors are held (a fault, not armed yet); a protocol with an
        enable signal sends it as 0, others ignore it.
        """

    def activation(self, side: int) -> list:
        """Build the frames that put the controller in velocity control and arm it."""
        return []

    def deactivation(self, side: int) -> list:
        """Build the frames that disarm the controller (after a zero set-point)."""
        return []

    def clear_errors(self, side: int) -> list:
        """Build the frames that clear the controller's latched errors."""
        return []

    def estop(self, side: int) -> list:
        """Build the controller's emergency-stop frames (none: the protocol has none)."""
        return []

    def watchdog_query(self, side: int) -> list:
        """Build the frames reading whether the controller's watchdog is on (none: cannot)."""
        return []

    def limits(self, side: int, velocity: float, current: float) -> list:
        """Return the limit frames: velocity [rev/s], current [A] (empty: no such frame)."""
        return []

    def poll(self, side: int, kind: str):
        """Build an RTR request of the frame carrying ``kind`` (None: cannot be polled)."""
        return None

    def describe(self, side: int) -> str:
        """Say how the controller of ``side`` is addressed (e.g. 'node 0')."""
        return ''
