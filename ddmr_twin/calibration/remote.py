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
bag comes back (its name, duration, warnings). Every round of the fit then sends each
worker a small task, the parameter vectors, and gets back a few sums per bag (the cost,
the normal equations of a Jacobian, counts for the robust scale), never the residuals:
:class:`RemoteProblem` is the :func:`~ddmr_twin.calibration.fit.calibrate` problem of such
data (:class:`~ddmr_twin.calibration.problem.Reductions`), and batches the p vectors of a
finite-difference Jacobian into one round.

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

from ddmr_twin.calibration.problem import Reductions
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
    heading: float | None = None    # None: what the recording says, else 0
    recorded_with: object = None


@dataclass
class DatasetSummary:
    """What this process keeps of a bag prepared on a worker (enough for the report)."""

    source: str
    duration: float             # time[-1] of the dataset [s]
    samples: int
    torque_source: str
    warnings: list = field(default_factory=list)
    terrain_source: str = ''    # where its slope and heading came from


def summary(dataset) -> DatasetSummary:
    """Return the :class:`DatasetSummary` of a prepared dataset."""
    return DatasetSummary(dataset.source, float(dataset.time[-1]), int(dataset.time.size),
                          dataset.torque_source, list(dataset.warnings),
                          dataset.terrain_source)


@dataclass
class _Share:
    """One worker's part: prepared datasets and its units ((dataset index, part, parts))."""

    datasets: dict
    units: list
    skipped: dict = field(default_factory=dict)     # dataset index -> why it was left out


def read_and_prepare(job: BagJob):
    """Read and prepare one bag: a :class:`~ddmr_twin.calibration.fit.Dataset`."""
    from ddmr_twin.calibration.bag import read_drive_log
    from ddmr_twin.calibration.dataset import prepare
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


def _read_on_worker(job: BagJob):
    if not os.access(job.path, os.R_OK):
        raise CalibrationError(
            f'{job.path}: cannot be read on the Dask worker {_worker_name()} (the bag '
            'paths must be readable by the workers, at the same path: a shared file '
            'system)')
    try:
        return read_and_prepare(job)
    except OSError as err:
        raise CalibrationError(f'{job.path}: cannot be read on the Dask worker '
                               f'{_worker_name()}: {err.strerror or err}') from None


def _read_one(index: int, job: BagJob, skip_bad: bool = False) -> tuple:
    """
    Run on a worker: read and prepare one bag; ``(index, dataset or None, why not)``.

    ``skip_bad``: a bag that cannot be read or prepared is left out (its reason returned)
    instead of failing.
    """
    from ddmr_twin.errors import LogError
    try:
        return index, _read_on_worker(job), ''
    except (LogError, CalibrationError) as err:
        if not skip_bad:
            raise
        return index, None, str(err)


def _make_share(read: list, units: list) -> _Share:
    """Run on a worker: the share of ``units`` from the :func:`_read_one` results ``read``."""
    datasets = {i: d for i, d, _ in read if d is not None}
    skipped = {i: why for i, d, why in read if d is None}
    return _Share(datasets, [u for u in units if u[0] in datasets], skipped)


def _summaries(share: _Share) -> tuple:
    return {i: summary(d) for i, d in share.datasets.items()}, dict(share.skipped)


def _datasets(share: _Share) -> dict:
    return share.datasets


def _subset(windows, part: np.ndarray):
    return replace(windows, starts=windows.starts[part], states=windows.states[part],
                   mask=windows.mask[part], torque_cache={})


def _share_windows(share: _Share, robot, options) -> list:
    """Return the forward method's windows of the share's units (a split bag's part)."""
    from ddmr_twin.calibration.residuals import shooting_windows
    windows = []
    for i, part, parts in share.units:
        w = shooting_windows(share.datasets[i], robot, options)
        if parts > 1:
            w = _subset(w, np.array_split(np.arange(w.starts.size), parts)[part])
        windows.append(w)
    return windows


def _squares_of(share: _Share, robot, scales, options) -> list:
    """
    Run on a worker: per unit, the squared residuals of ``robot`` summed per column, rows.

    Windows of the forward method start from ``robot``'s kinematics, as
    :func:`~ddmr_twin.calibration.fit.residual_rms` computes them here.
    """
    from ddmr_twin.calibration.problem import dataset_residuals, sums_of_squares
    datasets = [share.datasets[i] for i, _, _ in share.units]
    windows = _share_windows(share, robot, options) if options.method == 'forward' else None
    return [sums_of_squares(r) for r in
            dataset_residuals(datasets, windows, robot, scales, options.method)]


def _excitation_of(share: _Share, robot) -> dict:
    """Run on a worker: the excitation statistics of the share's datasets (index -> them)."""
    from ddmr_twin.calibration.excitation import excitation_statistics
    return {i: excitation_statistics(d, robot) for i, d in share.datasets.items()}


class _ShareProblem:
    """Run on a worker: the fit problem of one share, units in the share's order."""

    def __init__(self, share: _Share, robot, parameters, options) -> None:
        from ddmr_twin.calibration.problem import Problem
        self.units = share.units
        datasets = [share.datasets[i] for i, _, _ in self.units]
        windows = _share_windows(share, robot, options) if options.method == 'forward' \
            else None
        self.problem = Problem(datasets, robot, parameters, options, windows=windows)

    def evaluate(self, us: np.ndarray) -> list:
        return [self.problem.local(u) for u in us]


def _configure(share: _Share, robot, parameters, options) -> _ShareProblem:
    return _ShareProblem(share, robot, parameters, options)


def _evaluate(problem: _ShareProblem, us: np.ndarray) -> list:
    return problem.evaluate(us)


def _unit_call(problem: _ShareProblem, name: str, *args) -> list:
    """Run on a worker: ``unit_<name>`` of the share's problem (its replies per unit)."""
    return getattr(problem.problem, f'unit_{name}')(*args)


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
    """
    Bags read and prepared on the workers; ``summaries`` in the order of the jobs.

    With ``skip_bad`` a bag a worker cannot read or prepare is left out: ``skipped`` holds
    ``(path, reason)`` of each, ``kept`` the job indices of the others (whose order
    ``summaries``, the residuals and the datasets follow).
    """

    def __init__(self, executor, jobs: Sequence[BagJob], method: str,
                 skip_bad: bool = False,
                 progress: Callable[[int, int, str], None] | None = None) -> None:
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
        reads: dict = {}                # future of one bag's reading -> its path
        for g, worker in zip(groups, addresses):
            share_units = [units[j] for j in g]
            # loose restriction: a share goes to its own worker, and to another one if that
            # worker is lost (Dask then reads the share again there); each bag is a task
            # of its own, so that the progress counts bags
            read = [executor.submit(_read_one, i, self.jobs[i], skip_bad, workers=[worker],
                                    allow_other_workers=True)
                    for i in sorted({u[0] for u in share_units})]
            reads.update({f: self.jobs[i].path for f, i in
                          zip(read, sorted({u[0] for u in share_units}))})
            self.shares.append(executor.submit(_make_share, read, share_units,
                                               workers=[worker], allow_other_workers=True))
            self.placement.append(share_units)
        if progress is not None:
            from distributed import as_completed
            progress(0, len(reads), '')
            for done, future in enumerate(as_completed(list(reads),
                                                       loop=executor.client.loop), 1):
                if future.status == 'error':
                    executor.gather([future])       # raises the bag's error here
                progress(done, len(reads), reads[future])
        executor.forget(list(reads))
        found: dict = {}
        skipped: dict = {}
        for part, left_out in executor.gather([executor.submit(_summaries, s)
                                               for s in self.shares]):
            found.update(part)
            skipped.update(left_out)
        # a bag split over several workers is read by each: left out by all of them
        self.skipped = [(self.jobs[i].path, skipped[i]) for i in sorted(skipped)]
        self.kept = [i for i in range(count) if i not in skipped]
        self.placement = [[u for u in units if u[0] not in skipped]
                          for units in self.placement]
        self.summaries = [found[i] for i in self.kept]

    def datasets(self) -> list:
        """Bring the prepared datasets here (for the report plot)."""
        found: dict = {}
        for part in self.executor.gather([self.executor.submit(_datasets, s)
                                          for s in self.shares]):
            found.update(part)
        return [found[i] for i in self.kept]

    def _per_dataset(self, replies: list) -> list:
        """Per kept dataset, the pieces of ``replies`` (one list per share, per unit)."""
        position = {i: n for n, i in enumerate(self.kept)}
        pieces: list = [[] for _ in self.kept]
        for s, units in enumerate(self.placement):
            for k, (i, part, _) in enumerate(units):
                pieces[position[i]].append((part, replies[s][k]))
        return [[p for _, p in sorted(entry, key=lambda e: e[0])] for entry in pieces]

    def squares(self, robot, scales, options) -> list:
        """Per dataset, the squared residuals of ``robot`` summed per column, rows: a round."""
        from ddmr_twin.calibration.problem import combine_squares
        replies = self.executor.gather([self.executor.submit(_squares_of, s, robot,
                                                             tuple(scales), options)
                                        for s in self.shares])
        return [combine_squares(p) for p in self._per_dataset(replies)]

    def excitation(self, robot) -> list:
        """Excitation statistics per dataset, computed on the workers: one round."""
        found: dict = {}
        for part in self.executor.gather([self.executor.submit(_excitation_of, s, robot)
                                          for s in self.shares]):
            found.update(part)
        return [found[i] for i in self.kept]

    def problem(self, robot, parameters, options, progress=None) -> 'RemoteProblem':
        """Return the fit problem of these data (see :class:`RemoteProblem`)."""
        return RemoteProblem(self, robot, parameters, options, progress)

    def close(self) -> None:
        """Release the shares on the workers."""
        self.executor.forget(self.shares)
        for share in self.shares:
            share.release()
        self.shares = []


def load(executor, jobs: Sequence[BagJob], method: str, skip_bad: bool = False,
         progress: Callable[[int, int, str], None] | None = None) -> RemoteData:
    """
    Read and prepare the bags of ``jobs`` on the workers of ``executor``; they stay there.

    ``progress(done, total, path)`` after each bag read (a bag split among workers counts
    once per worker).
    """
    return RemoteData(executor, jobs, method, skip_bad, progress)


class RemoteProblem(Reductions):
    """
    The problem of data on the workers, as :class:`~ddmr_twin.calibration.problem.Problem`.

    Each worker builds its share's problem once (a future of its own, so Dask runs every
    round where the data are). A round sends the parameter vectors and gets back, per unit,
    what the solver asks (:class:`~ddmr_twin.calibration.problem.Reductions`): costs,
    normal equations, the sandwich's pieces, sums of squares, counts for the robust scale:
    a few hundred bytes per bag, not its residuals (:meth:`many` fetches those, for tests
    and benchmarks).
    """

    def __init__(self, data: RemoteData, robot, parameters, options,
                 progress: Callable[[int], None] | None = None) -> None:
        super().__init__(progress)
        self.data = data
        self.robot = robot
        self.parameters = parameters
        self.options = options
        self.scale = np.array([p.scale for p in parameters])
        self.rounds = 0                 # round trips to the workers
        executor = data.executor
        self.problems = [executor.submit(_configure, share, robot, parameters, options)
                         for share in data.shares]

    def values(self, u):
        return np.asarray(u) * self.scale

    def durations(self) -> list:
        return [s.duration for s in self.data.summaries]

    def _round(self, function, *args) -> list:
        """Run ``function(share problem, *args)`` on every worker: its replies per share."""
        executor = self.data.executor
        self.rounds += 1
        return executor.gather([executor.submit(function, p, *args) for p in self.problems])

    def per_dataset(self, name: str, *args) -> list:
        return self.data._per_dataset(self._round(_unit_call, name, *args))

    def many(self, us) -> list:
        """Residuals per dataset of each parameter vector of ``us``: one round."""
        us = np.atleast_2d(np.asarray(us, dtype=float))
        self.count(us)
        replies = self._round(_evaluate, us)
        out = []
        for k in range(us.shape[0]):
            pieces = self.data._per_dataset([reply[k] for reply in replies])
            out.append([p[0] if len(p) == 1 else np.concatenate(p, axis=0) for p in pieces])
        return out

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
    data.summaries = [summary(d) for d in datasets]
    data.skipped, data.kept = [], list(range(count))
    return data


__all__ = ['BagJob', 'DatasetSummary', 'load', 'read_and_prepare', 'RemoteData',
           'RemoteProblem', 'scatter', 'summary']
