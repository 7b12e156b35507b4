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

"""How a study command reports: tables on stdout (unless it prints JSON), files written."""

from __future__ import annotations

import math
import re


def safe_name(text: str) -> str:
    """``text`` as a file-name part: runs of other characters become ``_``."""
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', text)


def robot_named(name: str):
    """Load the robot ``name`` (in config/, or a YAML path); the model is imported here."""
    from ddmr_twin.config import load_robot
    return load_robot(name)


def say(args, text: str = '') -> None:
    """Print to stdout unless the command prints JSON there."""
    if not getattr(args, 'json', False):
        print(text)


def wrote(args, paths) -> None:
    """Say ``wrote PATH`` for each file written (None: not written)."""
    for path in paths:
        if path is not None:
            say(args, f'wrote {path}')


def percent(x: float) -> str:
    """Format a signed fraction in percent with one decimal (``nan`` when not finite)."""
    return 'nan' if not math.isfinite(x) else f'{round(100.0 * x, 1) + 0.0:+.1f}'


__all__ = ['percent', 'robot_named', 'safe_name', 'say', 'wrote']
