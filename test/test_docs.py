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

"""The documentation as a newcomer reads it: a short README, links that lead somewhere."""

from pathlib import Path
import re

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / 'README.md', REPO / 'CONTRIBUTING.md', REPO / 'CHANGELOG.md',
        *sorted((REPO / 'docs').glob('*.md'))]
LINK = re.compile(r'(?<!!)\[[^\]]*\]\(([^)\s]+)\)')


def _unfenced(text):
    """Return the text without fenced code blocks."""
    return re.sub(r'^```.*?^```', '', text, flags=re.S | re.M)


def _prose(text):
    """Return the text without fenced code blocks and inline code spans."""
    return re.sub(r'`[^`\n]*`', '', _unfenced(text))


def anchors(text):
    """Return the anchors GitHub gives the headings of a Markdown text."""
    seen, result = {}, set()
    for line in _unfenced(text).splitlines():
        match = re.match(r'#{1,6}\s+(.*?)\s*#*\s*$', line)
        if not match:
            continue
        title = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', match.group(1))
        slug = re.sub(r'[^\w\- ]', '', title.lower()).replace(' ', '-')
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        result.add(slug if count == 0 else f'{slug}-{count}')
    return result


def test_anchor_rules_match_github():
    assert anchors('# Replay and calibration\n## Live force monitoring (Foxglove, RViz)\n'
                   '### Performance\n### Performance\n```\n# not a heading\n```\n'
                   '## Hardware mode (`bench_can.py`)\n') == {
        'replay-and-calibration', 'live-force-monitoring-foxglove-rviz', 'performance',
        'performance-1', 'hardware-mode-bench_canpy'}


@pytest.mark.parametrize('path', DOCS, ids=lambda p: p.relative_to(REPO).as_posix())
def test_relative_links_resolve_and_their_anchors_exist(path):
    text = path.read_text(encoding='utf-8')
    broken = []
    for target in LINK.findall(_prose(text)):
        if re.match(r'[a-z]+:', target):
            continue                        # http(s), mailto: not checked offline
        file_part, _, anchor = target.partition('#')
        linked = (path.parent / file_part).resolve() if file_part else path
        if not linked.exists():
            broken.append(f'{target}: no file {file_part}')
        elif anchor and linked.suffix == '.md' and \
                anchor not in anchors(linked.read_text(encoding='utf-8')):
            broken.append(f'{target}: no heading #{anchor} in {linked.name}')
    assert not broken, broken


@pytest.mark.parametrize('path', DOCS, ids=lambda p: p.relative_to(REPO).as_posix())
def test_docs_stand_alone(path):
    # the thesis is cited by section; nothing outside the repository is named
    text = path.read_text(encoding='utf-8')
    assert not re.search(r'(?<![\w.])/(work|home|tmp|root)/', text), path
    assert '.txt' not in re.sub(r'requirements[\w-]*\.txt|HEADER\.txt', '', text), path


def test_readme_introduces():
    readme = (REPO / 'README.md').read_text(encoding='utf-8')
    assert len(readme.splitlines()) < 250
    first_block = readme.split('```')[1].strip().splitlines()
    assert [line.split('#')[0].strip() for line in first_block] == ['make demo', 'make test']
    # the README is the way in: every page of docs/ is linked from it
    linked = set(LINK.findall(readme))
    for page in (REPO / 'docs').glob('*.md'):
        assert any(t.split('#')[0] == f'docs/{page.name}' for t in linked), page.name
    for title in ('With ROS 2 installed (colcon)', 'Fleet calibration on a cluster'):
        assert f'## {title}' in readme


def test_docs_and_package_files_name_only_what_exists():
    readme = (REPO / 'README.md').read_text()
    by_hand = readme.split('To work in the venv by hand')[1].split('```')[1]
    assert 'NUMBA_CACHE_DIR' in by_hand
    assert '3.11 or 3.12' in readme
    for path in [REPO / 'README.md', REPO / 'CHANGELOG.md', REPO / 'CONTRIBUTING.md',
                 *(REPO / 'docs').glob('*.md'),
                 *(REPO / 'config').glob('*.yaml'), *(REPO / 'ddmr_twin').rglob('*.py')]:
        text = path.read_text()
        assert 'MODEL-NOTES' not in text and 'docs/NODE.md' not in text, path
    assert '## Reading decisions' in (REPO / 'docs' / 'MODEL.md').read_text()
    assert 'ament_index_python' in (REPO / 'package.xml').read_text()
    assert 'tests_require=' not in (REPO / 'setup.py').read_text()
    studies = (REPO / 'docs' / 'STUDIES.md').read_text()
    assert 'metres (not a fraction)' in studies and 'metres (not a fraction)' in readme


def test_studies_page_quotes_the_current_benchmark_figures():
    benchmarks = (REPO / 'docs' / 'BENCHMARKS.md').read_text()
    studies = (REPO / 'docs' / 'STUDIES.md').read_text()
    row = next(line for line in benchmarks.splitlines()
               if line.startswith('| `bench/bench_studies'))
    figure = row.split(' | ')[2]                # benchmark | what | current figure | target
    found = re.findall(r'(\d+(?:\.\d+)?) s (?:with 2 workers|in one process)', figure)
    assert len(found) == 2
    for value in found:
        assert f'{value} s' in studies
    speedup = re.search(r'(\d+)x$', figure.strip()).group(1)
    assert f'{speedup}x' in studies
