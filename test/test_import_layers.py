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

"""The layers of docs/ARCHITECTURE.md hold: import-linter's contracts in .importlinter."""

import configparser
from pathlib import Path
import re
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / '.importlinter'
PACKAGE = ROOT / 'ddmr_twin'
LINT = ('import sys; from importlinter.cli import lint_imports; '
        'sys.exit(lint_imports(config_filenames=(sys.argv[1],), no_cache=True, no_logo=True))')

pytest.importorskip('importlinter', reason='import-linter (requirements.txt) not installed')


def _lint(cwd: Path, pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    env = None
    if pythonpath is not None:
        import os
        env = dict(os.environ, PYTHONPATH=str(pythonpath))
    return subprocess.run([sys.executable, '-c', LINT, str(CONFIG)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def _layers() -> list:
    """Return the layers of the contract, top first: [[module, ...], ...]."""
    config = configparser.ConfigParser()
    config.read(CONFIG)
    text = config['importlinter:contract:layers']['layers']
    return [[m.strip() for m in re.split(r'[|:]', line)] for line in text.split('\n')
            if line.strip()]


def _top_level() -> set:
    """Return the packages and modules directly under ddmr_twin."""
    names = {p.stem for p in PACKAGE.glob('*.py') if p.stem != '__init__'}
    names |= {p.name for p in PACKAGE.iterdir() if (p / '__init__.py').is_file()}
    return {f'ddmr_twin.{n}' for n in names}


def test_the_contracts_hold():
    run = _lint(ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'BROKEN' not in run.stdout and 'KEPT' in run.stdout, run.stdout


def test_every_package_is_a_layer_of_the_contract_and_of_the_architecture_table():
    named = {m for layer in _layers() for m in layer}
    assert named == _top_level()
    table = (ROOT / 'docs' / 'ARCHITECTURE.md').read_text(encoding='utf-8')
    rows = [line for line in table.splitlines() if line.startswith('| ')]
    for module in _top_level():
        assert any(f'`{module}`' in row for row in rows), f'{module}: no row in ARCHITECTURE.md'


def test_an_upward_import_breaks_the_contract(tmp_path):
    # a copy of the package in which the calibration imports the node's topic table lazily,
    # as replay.py did before: lint-imports must fail and name the import
    shutil.copytree(PACKAGE, tmp_path / 'ddmr_twin',
                    ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))
    replay = tmp_path / 'ddmr_twin' / 'calibration' / 'replay.py'
    replay.write_text(replay.read_text(encoding='utf-8') + '\n\ndef _topics():\n'
                      '    from ddmr_twin.ros.interface import TOPICS\n    return TOPICS\n',
                      encoding='utf-8')
    run = _lint(tmp_path, pythonpath=tmp_path)
    assert run.returncode == 1, run.stdout + run.stderr
    assert 'ddmr_twin.calibration.replay -> ddmr_twin.ros.interface' in run.stdout, run.stdout
    assert 'layers (docs/ARCHITECTURE.md) BROKEN' in run.stdout


def test_the_model_imports_a_submodule_only_for_a_name_used():
    code = ('import sys; import ddmr_twin.model as m; '
            'before = sorted(k for k in sys.modules if k.startswith("ddmr_twin.model.")); '
            'm.MotorModel; '
            'after = sorted(k for k in sys.modules if k.startswith("ddmr_twin.model.")); '
            'names = [n for n in m.__all__ if getattr(m, n) is None]; '
            'print(before, "forward" in str(after), names)')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert run.stdout.split('\n')[0] == '[] False []', run.stdout + run.stderr
