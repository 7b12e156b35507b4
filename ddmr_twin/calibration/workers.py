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
Worker processes for calibrations over many bags: each reads its share and evaluates it.

A fleet's day of recordings is many bags; a fit evaluates the model on all of them once
per parameter vector. :class:`WorkerPool` starts ``workers`` processes, gives each a share
of the bags (balanced by size), lets each read and prepare its own share and keep it, and
then splits every model evaluation: the parent sends the parameter vector, each worker
returns the residuals of its bags. Only parameter vectors and residuals cross the pipes.

The processes come from a fork server that has imported the calibration modules (or are
spawned where there is none), never forked from the caller: the caller may have threads,
and a fork copies their locks in whatever state they happen to be.
"""

from __future__ import annotations

import multiprocessing
import os

from ddmr_twin.errors import CalibrationError, DdmrError
import numpy as np


def _serve(connection) -> None:
    """Worker loop: ('load', jobs), ('setup', shards...), ('eval', u); None stops it."""
    from ddmr_twin.calibration.bag import read_drive_log
    from ddmr_twin.calibration.fit import _Problem, prepare
    problem = None
    while True:
        request = connection.recv()
        if request is None:
            break
        kind, payload = request
        try:
            if kind == 'load':
                datasets = []
                for path, joints, topic, robot, options, slope, heading, recorder in payload:
                    log = read_drive_log(path, joints, topic)
                    dataset = prepare(log, robot, options, slope, None, heading, recorder)
                    dataset.warnings.extend(log.warnings)
                    datasets.append(dataset)
                connection.send(('ok', datasets))
            elif kind == 'setup':
                shards, robot, parameters, options = payload
                windows = [w for _, w in shards] if options.method == 'forward' else None
                problem = _Problem([d for d, _ in shards], robot, parameters, options,
                                   windows=windows)
                connection.send(('ok', None))
            else:
                connection.send(('ok', problem.local(payload)))
        except DdmrError as err:
            connection.send(('error', err))
        except Exception as err:  # noqa: B902 - reported to the parent, which raises it
            connection.send(('error', CalibrationError(f'worker: {type(err).__name__}: {err}')))
    connection.close()


def _context():
    methods = multiprocessing.get_all_start_methods()
    if 'forkserver' in methods:
        context = multiprocessing.get_context('forkserver')
        context.set_forkserver_preload(['ddmr_twin.calibration.workers',
                                        'ddmr_twin.calibration.fit'])
        return context
    return multiprocessing.get_context('spawn')


def _balance(sizes: list, groups: int) -> list:
    """Split the indices of ``sizes`` into ``groups`` of about equal total (largest first)."""
    out: list = [[] for _ in range(groups)]
    loads = [0] * groups
    for i in sorted(range(len(sizes)), key=lambda i: -sizes[i]):
        g = loads.index(min(loads))
        out[g].append(i)
        loads[g] += sizes[i]
    return [sorted(group) for group in out]


def _size(path) -> int:
    if os.path.isdir(path):
        return sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path))
    return os.path.getsize(path) if os.path.exists(path) else 0


def _subset(windows, part):
    from dataclasses import replace
    return replace(windows, starts=windows.starts[part], states=windows.states[part],
                   mask=windows.mask[part], torque_cache={})


class WorkerPool:
    """
    ``workers`` processes that read bags and share every model evaluation.

    The inverse method's unit of work is a bag (the caster angles integrate along all of
    it); the forward method's is a shooting window, so even one bag is split.
    """

    def __init__(self, workers: int) -> None:
        self.workers = int(workers)
        self.context = _context()
        self.connections: list = []
        self.processes: list = []
        self.assignment: list = []      # per worker: [(dataset index, window slice)]
        self.count = 0

    def _start(self, count: int) -> None:
        for _ in range(min(self.workers, count) - len(self.processes)):
            parent, child = self.context.Pipe()
            process = self.context.Process(target=_serve, args=(child,), daemon=True)
            process.start()
            child.close()
            self.connections.append(parent)
            self.processes.append(process)

    def _gather(self, connections=None) -> list:
        replies = [connection.recv() for connection in (connections or self.connections)]
        for status, value in replies:
            if status != 'ok':
                raise value
        return [value for _, value in replies]

    def load(self, jobs: list) -> list:
        """Read and prepare the bags of ``jobs`` (one tuple per bag) in the workers."""
        self._start(len(jobs))
        sizes = [_size(job[0]) for job in jobs]
        groups = _balance(sizes, len(self.processes))
        busy = []
        for group, connection in zip(groups, self.connections):
            if group:
                connection.send(('load', [jobs[i] for i in group]))
                busy.append((group, connection))
        out: list = [None] * len(jobs)
        replies = self._gather([c for _, c in busy])
        for (group, _), datasets in zip(busy, replies):
            for i, dataset in zip(group, datasets):
                out[i] = dataset
        return out

    def setup(self, datasets, robot, parameters, options, windows) -> None:
        """Split the work (bags, or windows) and send each worker its share."""
        if options.method == 'forward':
            units = [(i, k) for i, w in enumerate(windows) for k in range(w.starts.size)]
        else:
            units = [(i, None) for i in range(len(datasets))]
        self._start(len(units))
        n = len(self.processes)
        if options.method == 'forward':
            # contiguous runs of windows, equal in number per worker
            bounds = np.linspace(0, len(units), n + 1).round().astype(int)
            chunks = [units[bounds[j]:bounds[j + 1]] for j in range(n)]
        else:
            chunks = [[units[i] for i in group]
                      for group in _balance([d.time.size for d in datasets], n)]
        self.assignment = []
        self.count = len(datasets)
        for chunk, connection in zip(chunks, self.connections):
            shards = []
            assignment = []
            for i in sorted({i for i, _ in chunk}):
                if options.method == 'forward':
                    part = np.array([k for j, k in chunk if j == i])
                    shards.append((datasets[i], _subset(windows[i], part)))
                else:
                    shards.append((datasets[i], None))
                assignment.append(i)
            self.assignment.append(assignment)
            connection.send(('setup', (shards, robot, parameters, options)))
        self._gather()

    def evaluate(self, u) -> list:
        """Residuals of every dataset (in the original order) for normalised parameters."""
        u = np.asarray(u, dtype=float)
        for connection in self.connections:
            connection.send(('eval', u))
        parts: list = [[] for _ in range(self.count)]
        for assignment, residuals in zip(self.assignment, self._gather()):
            for i, residual in zip(assignment, residuals):
                parts[i].append(residual)
        return [np.concatenate(p, axis=0) if len(p) > 1 else p[0] for p in parts]

    def close(self) -> None:
        """Stop the workers (idempotent)."""
        for connection in self.connections:
            try:
                connection.send(None)
                connection.close()
            except OSError:
                pass
        for process in self.processes:
            process.join(timeout=5.0)
            if process.is_alive():
                process.terminate()
        self.connections, self.processes = [], []

    def __enter__(self) -> 'WorkerPool':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ['WorkerPool']
