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
What the CAN tests share: the robot, a wait helper, channel names and a rig factory.

Each test builds its rigs (a drive and the controllers it talks to, on python-can's
``virtual`` bus) through :func:`rigs`, which closes every rig it made when the test ends.
"""

import itertools
import time

from ddmr_twin.config import load_robot

ROBOT = load_robot('nico_bot')
_numbers = itertools.count()


def channel(prefix: str) -> str:
    """Return a virtual channel name no other rig of this process uses."""
    return f'{prefix}_{next(_numbers)}'


def wait_for(predicate, timeout: float = 3.0) -> bool:
    """Poll ``predicate`` every 5 ms until it holds or ``timeout`` [s] passed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def rigs(kind):
    """Yield ``make(*args, **kwargs)`` building ``kind`` rigs; close them all afterwards."""
    made = []

    def make(*args, **kwargs):
        made.append(kind(*args, **kwargs))
        return made[-1]
    yield make
    for rig in made:
        rig.close()
