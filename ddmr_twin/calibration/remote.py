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
Calibration data kept on Dask workers: each reads and prepares its share of the bags once.

A fleet's recordings are many bags; a fit evaluates the model on all of them once per
parameter vector. :func:`load` splits the bags among the workers of an
:class:`~ddmr_twin.parallel.Executor` (balanced by file size), and each worker reads and
prepares its share and keeps it (a Dask future this process holds). Only a summary of each
bag comes back (its name, duration, warnings). Every round of model evaluations then sends
each worker a small task, the parameter vectors, and gets back the residuals of its bags:
:class:`RemoteProblem` is the :func:`~ddmr_twin.calibration.fit.calibrate` problem of such
data, and batches the p + 1 vectors of a finite-difference Jacobian into one round.

The inverse method's unit of work is a bag (the caster angles integrate along all of it);
the forward method's is a shooting window, so with fewer bags than workers a bag's windows
are split among several workers (each of which reads that bag).

The bag paths must be readable by the workers, at the same path (a shared file system):
a worker that cannot read one names the bag and itself. A worker lost during a fit is
replaced by another: Dask reads its share again there, from the same bags, and the fit
goes on with the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import os
from typing import Callable, Sequence

from ddmr_twin.errors import CalibrationError
import numpy as np


@dataclass(frozen=True)
class BagJob:
    """How to read and prepare one bag (what ``calibrate`` would do with it here)."""

    path: str
    joints: tuple
    topic: str | None
    robot: object               # RobotParameters: the initial values
    options: object             # FitOptions
    slope: float | None = None
    heading: float = 0.0
    recorded_with: object = None


@dataclass
class DatasetSummary:
    """What this process keeps of a bag prepared on a worker (enough for the report)."""

    source: str
    duration: float             # time[-1] of the dataset [s]
    samples: int
    torque_source: str
    warnings: list = field(default_factory=list)


@dataclass
class _Share:
    """One worker's part: prepared datasets and its units ((dataset index, part, parts))."""

    datasets: dict
    units: list


def read_and_prepare(job: BagJob):
    """Read and prepare one bag: a :class:`~ddmr_twin.calibration.fit.Dataset`."""
    from ddmr_twin.calibration.bag import read_drive_log
    from ddmr_twin.calibration.fit import prepare
    log = read_drive_log(job.path, job.joints, job.topic)
    dataset = prepare(log, job.robot, job.options, job.slope, None, job.heading,
                      job.recorded_with)
    dataset.warnings.extend(log.warnings)
    return dataset


def _worker_name() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return 'this process'


def _load_share(jobs: dict, units: list) -> _Share:
    """Run on a worker: read and prepare the bags of ``units`` (``jobs``: index -> BagJob)."""
    datasets = {}
    for index in sorted({u[0] for u in units}):
        job = jobs[index]
        if not os.access(job.path, os.R_OK):
            raise CalibrationError(
                f'{job.path}: cannot be read on the Dask worker {_worker_name()} (the bag '
                'paths must be readable by the workers, at the same path: a shared file '
                'system)')
        try:
            datasets[index] = read_and_prepare(job)
        except OSError as err:
            raise CalibrationError(f'{job.path}: cannot be read on the Dask worker '
                                   f'{_worker_name()}: {err.strerror or err}') from None
    return _Share(datasets, list(units))


def _summaries(share: _Share) -> dict:
    return {i: DatasetSummary(d.source, float(d.time[-1]), int(d.time.size), d.torque_source,
                              list(d.warnings)) for i, d in share.datasets.items()}


def _datasets(share: _Share) -> dict:
    return share.datasets


def _subset(windows, part: np.ndarray):
    return replace(windows, starts=windows.starts[part], states=windows.states[part],
                   mask=windows.mask[part], torque_cache={})


class _ShareProblem:
    """Run on a worker: the fit problem of one share, units in the share's order."""

    def __init__(self, share: _Share, robot, parameters, options) -> None:
        from ddmr_twin.calibration.fit import _Problem, shooting_windows
        self.units = share.units
        datasets = [share.datasets[i] for i, _, _ in self.units]
        windows = None
        if options.method == 'forward':
            windows = []
            for (i, part, parts), dataset in zip(self.units, datasets):
                w = shooting_windows(dataset, robot, options)
                if parts > 1:
                    w = _subset(w, np.array_split(np.arange(w.starts.size), parts)[part])
                windows.append(w)
        self.problem = _Problem(datasets, robot, parameters, options, windows=windows)

    def evaluate(self, us: np.ndarray) -> list:
        return [self.problem.local(u) for u in us]

    def labels(self, length: float) -> list:
        from ddmr_twin.calibration.fit import block_labels
        return [block_labels(d, w, length, 0) for d, w in
                zip(self.problem.datasets, self.problem.windows or [None] * len(self.units))]


def _configure(share: _Share, robot, parameters, options) -> _ShareProblem:
    return _ShareProblem(share, robot, parameters, options)


def _evaluate(problem: _ShareProblem, us: np.ndarray) -> list:
    return problem.evaluate(us)


def _labels(problem: _ShareProblem, length: float) -> list:
    return problem.labels(length)


def _file_size(path: str) -> int:
    try:
        if os.path.isdir(path):
            return sum(e.stat().st_size for e in os.scandir(path) if e.is_file())
        return os.path.getsize(path)
    except OSError:
        return 1


def _balance(sizes: Sequence[float], groups: int) -> list:
    """Split the indices of ``sizes`` into ``groups`` of about equal total (largest first)."""
    out: list = [[] for _ in range(groups)]
    loads = [0.0] * groups
    for i in sorted(range(len(sizes)), key=lambda i: (-sizes[i], i)):
        g = loads.index(min(loads))
        out[g].append(i)
        loads[g] += sizes[i]
    return [sorted(group) for group in out]


class RemoteData:
    """Bags read and prepared on the workers; ``summaries`` in the order of the jobs."""

    def __init__(self, executor, jobs: Sequence[BagJob], method: str) -> None:
        self.executor = executor
        self.jobs = list(jobs)
        addresses = executor.worker_addresses()
        n = len(addresses)
        count = len(self.jobs)
        parts = max(1, -(-n // max(count, 1))) if method == 'forward' else 1
        units = [(i, part, parts) for i in range(count) for part in range(parts)]
        sizes = [_file_size(self.jobs[i].path) / parts for i, _, _ in units]
        groups = [g for g in _balance(sizes, min(n, len(units))) if g]
        self.shares = []
        self.placement: list = []       # per share: its units
        for g, worker in zip(groups, addresses):
            share_units = [units[j] for j in g]
            jobs_needed = {i: self.jobs[i] for i, _, _ in share_units}
            # loose restriction: a share goes to its own worker, and to another one if that
            # worker is lost (Dask then reads the share again there)
            self.shares.append(executor.submit(_load_share, jobs_needed, share_units,
                                               workers=[worker], allow_other_workers=True))
            self.placement.append(share_units)
        found: dict = {}
        for part in executor.gather([executor.submit(_summaries, s) for s in self.shares]):
            found.update(part)
        self.summaries = [found[i] for i in range(count)]

    def datasets(self) -> list:
        """Bring the prepared datasets here (for the report plot)."""
        found: dict = {}
        for part in self.executor.gather([self.executor.submit(_datasets, s)
                                          for s in self.shares]):
            found.update(part)
        return [found[i] for i in range(len(self.jobs))]

    def problem(self, robot, parameters, options, progress=None) -> 'RemoteProblem':
        """Return the fit problem of these data (see :class:`RemoteProblem`)."""
        return RemoteProblem(self, robot, parameters, options, progress)

    def close(self) -> None:
        """Release the shares on the workers."""
        self.executor.forget(self.shares)
        for share in self.shares:
            share.release()
        self.shares = []


def load(executor, jobs: Sequence[BagJob], method: str) -> RemoteData:
    """Read and prepare the bags of ``jobs`` on the workers of ``executor``; they stay there."""
    return RemoteData(executor, jobs, method)


class RemoteProblem:
    """
    The residuals of data on the workers, as :class:`~ddmr_twin.calibration.fit._Problem`.

    Each worker builds its share's problem once (a future of its own, so Dask runs every
    evaluation where the data are); :meth:`many` is one round for several parameter vectors.
    """

    def __init__(self, data: RemoteData, robot, parameters, options,
                 progress: Callable[[int], None] | None = None) -> None:
        self.data = data
        self.robot = robot
        self.parameters = parameters
        self.options = options
        self.scale = np.array([p.scale for p in parameters])
        self.evaluations = 0
        self.rounds = 0                 # round trips to the workers
        self.progress = progress
        executor = data.executor
        self.problems = [executor.submit(_configure, share, robot, parameters, options)
                         for share in data.shares]
        count = len(data.jobs)
        # where each dataset's residuals come from: [(share, position)] in part order
        self.sources: list = [[] for _ in range(count)]
        for s, units in enumerate(data.placement):
            for position, (i, part, _) in enumerate(units):
                self.sources[i].append((part, s, position))
        for entry in self.sources:
            entry.sort()

    def values(self, u):
        return np.asarray(u) * self.scale

    def _assemble(self, replies: list, k: int) -> list:
        out = []
        for entry in self.sources:
            pieces = [replies[s][k][position] for _, s, position in entry]
            out.append(pieces[0] if len(pieces) == 1 else np.concatenate(pieces, axis=0))
        return out

    def many(self, us) -> list:
        """Residuals per dataset of each parameter vector of ``us``: one round."""
        us = np.atleast_2d(np.asarray(us, dtype=float))
        for _ in range(us.shape[0]):
            self.evaluations += 1
            if self.progress is not None:
                self.progress(self.evaluations)
        executor = self.data.executor
        self.rounds += 1
        replies = executor.gather([executor.submit(_evaluate, p, us) for p in self.problems])
        return [self._assemble(replies, k) for k in range(us.shape[0])]

    def per_dataset(self, u) -> list:
        return self.many([u])[0]

    def __call__(self, u) -> np.ndarray:
        return np.concatenate([r.ravel() for r in self.per_dataset(u)])

    def groups(self) -> np.ndarray:
        from ddmr_twin.calibration.fit import block_length
        length = block_length([s.duration for s in self.data.summaries], self.options)
        executor = self.data.executor
        replies = executor.gather([executor.submit(_labels, p, length)
                                   for p in self.problems])
        labels = []
        for i, entry in enumerate(self.sources):
            pieces = [replies[s][position] for _, s, position in entry]
            labels.append(np.concatenate(pieces) + i * 10_000_000)
        return np.concatenate(labels)

    def close(self) -> None:
        """Release the problems on the workers."""
        self.data.executor.forget(self.problems)
        for problem in self.problems:
            problem.release()
        self.problems = []


def scatter(executor, datasets: Sequence, method: str) -> RemoteData:
    """Datasets prepared here, sent to the workers (the API's ``calibrate(workers=N)``)."""
    data = RemoteData.__new__(RemoteData)
    data.executor = executor
    data.jobs = [None] * len(datasets)
    addresses = executor.worker_addresses()
    n = len(addresses)
    count = len(datasets)
    parts = max(1, -(-n // max(count, 1))) if method == 'forward' else 1
    units = [(i, part, parts) for i in range(count) for part in range(parts)]
    sizes = [datasets[i].time.size / parts for i, _, _ in units]
    groups = [g for g in _balance(sizes, min(n, len(units))) if g]
    data.shares, data.placement = [], []
    for g, worker in zip(groups, addresses):
        share_units = [units[j] for j in g]
        share = _Share({i: datasets[i] for i, _, _ in share_units}, share_units)
        [future] = executor.client.scatter([share], workers=[worker])
        data.shares.append(future)
        data.placement.append(share_units)
    data.summaries = [DatasetSummary(d.source, float(d.time[-1]), int(d.time.size),
                                     d.torque_source, list(d.warnings)) for d in datasets]
    return data


__all__ = ['BagJob', 'DatasetSummary', 'load', 'read_and_prepare', 'RemoteData',
           'RemoteProblem', 'scatter']
