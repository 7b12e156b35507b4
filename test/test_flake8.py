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

"""ament_flake8 over the package, with the flake8 settings of ament_lint jazzy."""

from pathlib import Path
import subprocess
import sys

import pytest

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
RUN = ('import sys; from ament_flake8.main import main_with_errors; rc, errors = '
       'main_with_errors(argv=[]); print("\\n".join(errors)); sys.exit(rc)')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # ament_flake8 checks the current directory and skips folders starting with '.' or '_'
    # (.venv, .cache), as under `colcon test`, which runs in the package folder. It runs in
    # a fresh interpreter: flake8 forks worker processes, and forking this test process
    # after other tests started DDS and numba threads can deadlock the workers.
    result = subprocess.run([sys.executable, '-c', RUN], cwd=PACKAGE_ROOT, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, \
        'Found code style errors / warnings:\n' + result.stdout + result.stderr
