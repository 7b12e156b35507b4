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
Copyright and license header of every Python file.

ament_copyright has no PyPI wheel, so the pip-only venv (requirements.txt) does not have
it. Where it cannot be imported, a local check stands in for it: every non-empty Python
file under ddmr_twin/, test/, bench/, launch/ and setup.py starts (after an optional
shebang or coding line) with a copyright line and the Apache-2.0 notice of
docs/HEADER.txt, which is the header ament_copyright's apache2 template expects.
"""

from pathlib import Path
import re

import pytest

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
CHECKED_DIRS = ('ddmr_twin', 'test', 'bench', 'launch')
CHECKED_FILES = ('setup.py',)

COPYRIGHT_LINE = re.compile(r'^# Copyright \d{4}(-\d{4})?(, \d{4}(-\d{4})?)* \S.*$')
LICENSE_LINES = (
    '#',
    '# Licensed under the Apache License, Version 2.0 (the "License");',
    '# you may not use this file except in compliance with the License.',
    '# You may obtain a copy of the License at',
    '#',
    '#     http://www.apache.org/licenses/LICENSE-2.0',
    '#',
    '# Unless required by applicable law or agreed to in writing, software',
    '# distributed under the License is distributed on an "AS IS" BASIS,',
    '# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.',
    '# See the License for the specific language governing permissions and',
    '# limitations under the License.',
)


def header_problem(text):
    """Return what is wrong with the header of a Python source text, or None if nothing."""
    lines = text.splitlines()
    if not text.strip():
        return None  # ament_copyright skips empty files too
    index = 0
    if lines[index].startswith('#!'):
        index += 1
    if index < len(lines) and re.match(r'^#.*coding[:=]', lines[index]):
        index += 1
    while index < len(lines) and not lines[index].strip():
        index += 1
    if index == len(lines) or not COPYRIGHT_LINE.match(lines[index]):
        return 'could not find copyright notice'
    notice = tuple(line.rstrip() for line in lines[index + 1:index + 1 + len(LICENSE_LINES)])
    if notice != LICENSE_LINES:
        return 'license notice differs from docs/HEADER.txt (Apache-2.0)'
    return None


def checked_files(root):
    """Yield the Python files that the local check covers, skipping '.' and '_' folders."""
    for name in CHECKED_DIRS:
        for path in sorted((root / name).rglob('*.py')):
            folders = path.relative_to(root).parts[:-1]
            if not any(folder.startswith(('.', '_')) for folder in folders):
                yield path
    for name in CHECKED_FILES:
        if (root / name).is_file():
            yield root / name


def local_copyright_problems(root):
    """Return one line per file without the expected header, and per missing LICENSE."""
    problems = []
    for path in checked_files(root):
        problem = header_problem(path.read_text(encoding='utf-8'))
        if problem:
            problems.append('%s: %s' % (path.relative_to(root), problem))
    license_file = root / 'LICENSE'
    if not license_file.is_file() or 'Apache License' not in license_file.read_text():
        problems.append('LICENSE: missing or not the Apache License 2.0')
    return problems


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright(monkeypatch):
    monkeypatch.chdir(PACKAGE_ROOT)
    try:
        from ament_copyright.main import main
    except ImportError:
        problems = local_copyright_problems(PACKAGE_ROOT)
        assert not problems, 'Found errors:\n' + '\n'.join(problems)
    else:
        rc = main(argv=['.', 'test'])
        assert rc == 0, 'Found errors'


HEADER = '# Copyright 2026 ddmr_twin developers\n' + '\n'.join(LICENSE_LINES) + '\n'


@pytest.mark.parametrize(('text', 'problem'), [
    (HEADER + '\n"""Docstring."""\n', None),
    ('#!/usr/bin/env python3\n' + HEADER, None),
    ('#!/usr/bin/env python3\n# -*- coding: utf-8 -*-\n\n' + HEADER, None),
    (HEADER.replace('2026', '2025-2026'), None),
    ('', None),
    ('"""Docstring."""\n', 'could not find copyright notice'),
    (HEADER.replace('Copyright 2026 ', 'Copyright '), 'could not find copyright notice'),
    (HEADER.replace('OR CONDITIONS ', ''), 'license notice differs'),
    (HEADER.replace('# limitations under the License.\n', ''), 'license notice differs'),
])
def test_local_header_check(text, problem):
    found = header_problem(text)
    if problem is None:
        assert found is None
    else:
        assert found is not None and found.startswith(problem)


def test_header_template_is_what_the_check_expects():
    template = (PACKAGE_ROOT / 'docs' / 'HEADER.txt').read_text(encoding='utf-8')
    assert header_problem(template) is None
