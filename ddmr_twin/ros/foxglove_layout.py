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
``config/foxglove_layout.json``, generated from the topic table (:data:`TOPICS`).

``python -m ddmr_twin.ros.foxglove_layout [--write]`` prints (or writes) the layout: the 3D
panel following ``base_link`` with the robot (``robot_description``) and the force arrows
(``~/force_markers``), plots of the drive forces (model vs measured), the traction margin,
the normal loads, the chassis shear and splay and the model residual, and the diagnostics.
Every plotted path is taken from the table through :func:`message_path`, which refuses a
topic or field the table does not have; topics are resolved as a node named ``ddmr_twin`` in
the root namespace publishes them. Import it in Foxglove with Layouts, Import from file.
"""

from __future__ import annotations

import json
from pathlib import Path
import sys

from ddmr_twin.ros.interface import TOPICS

NODE = 'ddmr_twin'
LAYOUT_FILE = Path(__file__).resolve().parents[2] / 'config' / 'foxglove_layout.json'
_BY_NAME = {t.name: t for t in TOPICS}


def resolved(name: str) -> str:
    """Absolute name of a table topic for the node ``/ddmr_twin`` (``~/x``: ``/ddmr_twin/x``)."""
    if name.startswith('/'):
        return name
    if name.startswith('~/'):
        return f'/{NODE}/{name[2:]}'
    return f'/{name}'


def message_path(topic: str, field: str) -> str:
    """Return Foxglove's message path ``/topic.field``; KeyError for what the table lacks."""
    entry = _BY_NAME.get(topic)
    if entry is None or entry.direction != 'pub':
        raise KeyError(f'{topic}: not a published topic of the table')
    if field not in [f.path for f in entry.fields]:
        raise KeyError(f'{topic}: no field {field} in the table')
    return f'{resolved(topic)}.{field}'


def _plot(title: str, series) -> dict:
    return {
        'title': title,
        'paths': [{'value': message_path(topic, field), 'label': label, 'enabled': True,
                   'timestampMethod': 'headerStamp'} for topic, field, label in series],
        'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True,
        'legendDisplay': 'floating', 'isSynced': True, 'xAxisVal': 'timestamp',
    }


def layout() -> dict:
    """Build the layout: a Foxglove layout document (panels by id and their arrangement)."""
    markers, description = resolved('~/force_markers'), resolved('robot_description')
    for name in ('~/force_markers', 'robot_description', '/diagnostics'):
        assert _BY_NAME[name].direction == 'pub'
    wheels = (('~/wheel_left/wrench', 'W1'), ('~/wheel_right/wrench', 'W2'))
    casters = (('~/caster_left/wrench', 'C1'), ('~/caster_right/wrench', 'C2'))
    scene = {
        'cameraState': {'distance': 14.0, 'perspective': True, 'phi': 55.0,
                        'thetaOffset': 135.0, 'targetOffset': [1.8, 0.0, 0.0], 'fovy': 45.0,
                        'near': 0.1, 'far': 5000.0},
        'followMode': 'follow-pose', 'followTf': 'base_link',
        'scene': {'transforms': {'labelSize': 0.1, 'axisScale': 0.5}},
        'transforms': {},
        'topics': {markers: {'visible': True}},
        'layers': {
            'grid': {'visible': True, 'layerId': 'foxglove.Grid', 'frameId': 'odom',
                     'size': 40, 'divisions': 40, 'lineWidth': 1, 'color': '#248eff40',
                     'position': [0, 0, 0], 'rotation': [0, 0, 0], 'order': 1},
            'robot': {'visible': True, 'layerId': 'foxglove.Urdf', 'sourceType': 'topic',
                      'topic': description, 'label': 'robot (robot_description)',
                      'order': 2},
        },
        'publish': {'type': 'point', 'poseTopic': '', 'pointTopic': '', 'poseEstimateTopic':
                    ''},
        'imageMode': {},
    }
    panels = {
        '3D!robot': scene,
        'Plot!drive': _plot('drive force F1, F2: model vs measured [N]', [
            *((t, 'wrench.force.x', f'{w} model') for t, w in wheels),
            ('~/drive_force_measured', 'vector.x', 'W1 measured'),
            ('~/drive_force_measured', 'vector.y', 'W2 measured')]),
        'Plot!residual': _plot('model residual, measured - model [N]', [
            ('~/drive_force_residual', 'vector.x', 'W1'),
            ('~/drive_force_residual', 'vector.y', 'W2')]),
        'Plot!margin': _plot('traction margin 1 - |F|/(mu N) [-]', [
            ('~/traction_margin', 'vector.x', 'W1'), ('~/traction_margin', 'vector.y', 'W2')]),
        'Plot!loads': _plot('normal loads N1..N4 [N]', [
            *((t, 'wrench.force.z', w) for t, w in wheels + casters)]),
        'Plot!chassis': _plot('chassis shear F17 / splay F18 [N]', [
            ('~/chassis', 'vector.x', 'shear F17'), ('~/chassis', 'vector.y', 'splay F18')]),
        'DiagnosticSummary!diagnostics': {'minLevel': 0, 'pinnedIds': [],
                                          'hardwareIdFilter': '', 'sortByLevel': True,
                                          'topicToRender': resolved('/diagnostics')},
    }
    return {
        'configById': panels,
        'globalVariables': {},
        'userNodes': {},
        'playbackConfig': {'speed': 1},
        'layout': {
            'direction': 'row',
            'first': {'direction': 'column', 'first': '3D!robot',
                      'second': 'DiagnosticSummary!diagnostics', 'splitPercentage': 70},
            'second': {
                'direction': 'column',
                'first': {'direction': 'column', 'first': 'Plot!drive',
                          'second': 'Plot!residual'},
                'second': {'direction': 'column',
                           'first': {'direction': 'row', 'first': 'Plot!margin',
                                     'second': 'Plot!loads'},
                           'second': 'Plot!chassis'},
            },
            'splitPercentage': 55,
        },
    }


def layout_text() -> str:
    """Return the layout as the file holds it (2-space JSON, trailing newline)."""
    return json.dumps(layout(), indent=2) + '\n'


def main(argv=None) -> int:
    """Print the layout; ``--write`` writes config/foxglove_layout.json."""
    argv = sys.argv[1:] if argv is None else argv
    if '--write' in argv:
        LAYOUT_FILE.write_text(layout_text(), encoding='utf-8')
        return 0
    print(layout_text(), end='')
    return 0


if __name__ == '__main__':
    sys.exit(main())
