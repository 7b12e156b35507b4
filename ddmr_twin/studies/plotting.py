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
PNG plots of the studies, drawn with matplotlib's Agg backend (imported on first use).

Each function takes plain data and a file name, draws one figure the way the thesis's
figures are laid out (a quantity against a dimension or against time, units on the axes),
writes it and closes it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence


def _pyplot():
    import matplotlib
    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def panels(path, title: str, xlabel: str, panels_: Sequence[Mapping], ncols: int = 2,
           markers: bool = True) -> Path:
    """
    Draw a grid of line plots sharing ``xlabel``.

    Each panel is a mapping with ``ylabel`` and ``series``: a list of
    ``(label, xs, ys)``; optional ``hlines``: a list of ``(label, y)``; optional
    ``xlabel`` (overrides), ``title`` and ``equal`` (equal axis scales, for paths).
    """
    plt = _pyplot()
    n = len(panels_)
    ncols = min(ncols, n)
    nrows = (n + ncols - 1) // ncols
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 3.8 * nrows), squeeze=False)
    for ax, panel in zip(axes.flat, panels_):
        for label, xs, ys in panel['series']:
            ax.plot(xs, ys, marker='o' if markers and len(xs) <= 40 else None, markersize=3,
                    linewidth=1.2, label=label)
        for label, y in panel.get('hlines', ()):
            ax.axhline(y, linestyle='--', linewidth=1.0, color='k' if 'max' in label else 'grey',
                       label=label)
        ax.set_xlabel(panel.get('xlabel', xlabel))
        ax.set_ylabel(panel['ylabel'])
        if panel.get('title'):
            ax.set_title(panel['title'], fontsize=9)
        if panel.get('equal'):
            ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
        labelled = [s for s in panel['series'] if s[0]] + list(panel.get('hlines', ()))
        if 1 < len(labelled) <= 12 or (labelled and panel.get('legend')):
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)
