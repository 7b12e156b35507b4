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
One executor for all parallel work (calibration, design studies): a Dask client.

:class:`Executor` is what the commands share:

* ``--scheduler ADDRESS`` (or Dask's own ``DASK_SCHEDULER_ADDRESS``) connects to an
  existing Dask cluster (``tcp://host:8786``: a workstation's ``dask scheduler`` and
  ``dask worker`` processes, Slurm, Kubernetes). Its workers must have ddmr_twin installed,
  the same version as here (checked before any work is sent), and read the same paths.
* Otherwise ``--workers N`` > 1 starts a local cluster of N processes with one thread
  each, listening on 127.0.0.1 only, without a dashboard unless ``--dashboard``; the
  command closes it when it ends.
* ``--workers 1`` runs everything in this process, without any cluster (the callers then
  skip Dask altogether: fastest for small jobs, and what tests of the numerics use).

Ctrl-C cancels the submitted work and closes a local cluster (``KeyboardInterrupt``
propagates: the commands exit with 130). A scheduler nobody answers at gives one
:class:`ParallelError` naming the address, after Dask's connect timeout
(``distributed.comm.timeouts.connect``, e.g. ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s``).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import threading
from typing import Callable, Sequence

from ddmr_twin.errors import DdmrError

SCHEDULER_VARIABLE = 'DASK_SCHEDULER_ADDRESS'
WORKER_WAIT = 60.0          # [s] a cluster without workers: wait this long for the first one
MAX_WORKERS = 1024
# the local workers keep glibc's own allocator tuning: the nanny's MALLOC_TRIM_THRESHOLD_
# (Dask's default 64 KiB, to hand freed memory back to the system at once) also turns off
# glibc's adaptive mmap threshold, so that every array above 128 KiB is mapped and
# page-faulted afresh; the calibration's evaluations ran 25-40 % slower on such workers
# (None unsets a variable of Dask's list; OMP_NUM_THREADS=1 and its kin stay)
LOCAL_WORKER_ENVIRONMENT = {'distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_': None}
# evaluated on every worker: the version of its ddmr_twin, None where it is not installed
# (a builtin and a string travel to any worker; a function of ours would need ddmr_twin
# there to be unpickled, and then fail before it can say so)
_VERSION_EXPRESSION = ("__import__('importlib.util').util.find_spec('ddmr_twin') and "
                       "__import__('ddmr_twin').__version__")


class ParallelError(DdmrError):
    """The Dask cluster cannot be reached, has no usable workers, or lost the work."""


def default_workers() -> int:
    """Local worker processes by default: the CPUs of this machine."""
    return max(1, os.cpu_count() or 1)


def add_arguments(parser: argparse.ArgumentParser, what: str = 'the work',
                  default_note: str = '') -> None:
    """
    Add ``--workers``, ``--scheduler`` and ``--dashboard`` (a group of their own).

    ``--workers`` is None when not given (:class:`Executor`: the CPUs), so that a command
    can choose one process for work too small for a cluster (``default_note`` says when).
    """
    from ddmr_twin.arguments import integer
    group = parser.add_argument_group('parallel execution (Dask)')
    group.add_argument('--workers', type=integer(at_least=1, at_most=MAX_WORKERS),
                       default=None, metavar='N',
                       help=f'local worker processes that share {what} (default: the CPUs, '
                            f'{default_workers()} here{default_note}; 1: all in this '
                            'process, no cluster); ignored with --scheduler')
    group.add_argument('--scheduler', default=None, metavar='ADDRESS',
                       help='Dask scheduler of an existing cluster, tcp://HOST:8786 '
                            f'(default: ${SCHEDULER_VARIABLE} if set, else a local cluster); '
                            'its workers need the same ddmr_twin version and must read the '
                            'same file paths')
    group.add_argument('--dashboard', action='store_true',
                       help="local cluster: serve Dask's dashboard on 127.0.0.1 (needs "
                            'bokeh); the address is printed')


def from_arguments(args: argparse.Namespace, quiet: bool = False) -> 'Executor':
    """Return the executor of parsed :func:`add_arguments` options."""
    workers = getattr(args, 'workers', 1)
    return Executor(workers=default_workers() if workers is None else workers,
                    scheduler=getattr(args, 'scheduler', None),
                    dashboard=getattr(args, 'dashboard', False), quiet=quiet)


def _quiet_dask_logs() -> None:
    # the CLI reports failures itself, in one line; Dask's own log lines (a worker lost,
    # a connection closed while shutting down) would only repeat them as noise
    for name in ('distributed', 'tornado'):
        logging.getLogger(name).setLevel(logging.CRITICAL)


class Executor:
    """
    A Dask client, started on first use: a remote cluster's or a local one's.

    ``distributed`` is False for ``workers == 1`` without a scheduler: callers run in this
    process then and never touch :attr:`client`. Use as a context manager, or call
    :meth:`close`.
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None,
                 dashboard: bool = False, quiet: bool = False) -> None:
        self.workers = max(1, int(workers))
        if scheduler is None:
            scheduler = os.environ.get(SCHEDULER_VARIABLE) or None
        self.scheduler = scheduler
        self.dashboard = dashboard
        self.quiet = quiet
        self._client = None
        self._cluster = None
        self._futures: set = set()
        self._lock = threading.Lock()
        self._tracking = threading.Lock()      # _futures, added to from several threads

    @property
    def distributed(self) -> bool:
        """Tell whether work goes to Dask workers (False: run it in this process)."""
        return self.scheduler is not None or self.workers > 1

    def __enter__(self) -> 'Executor':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- the client ----------------------------------------------------------------------

    @property
    def client(self):
        """Return the Dask client, connected (or its local cluster started) on first use."""
        with self._lock:            # threads of one command (calibrate-fleet) share it
            if self._client is None:
                self._start()
        return self._client

    def _start(self) -> None:
        try:
            import dask
            from distributed import Client
        except ImportError as err:
            raise ParallelError(
                f'more than one worker and --scheduler need Dask distributed ({err}): pip '
                'install "dask[distributed]" (Debian/Ubuntu: apt install python3-distributed)'
            ) from None
        _quiet_dask_logs()
        if self.scheduler is not None:
            timeout = dask.utils.parse_timedelta(
                dask.config.get('distributed.comm.timeouts.connect'), default='s')
            try:
                self._client = Client(self.scheduler, timeout=timeout,
                                      set_as_default=False)
            except (OSError, TimeoutError, ValueError, TypeError) as err:
                reason = ' '.join(str(err).split()) or type(err).__name__
                reason = '' if reason.startswith('Timed out') else f': {reason}'
                raise ParallelError(
                    f'cannot reach the Dask scheduler at {self.scheduler} (--scheduler or '
                    f'${SCHEDULER_VARIABLE}) within {timeout:g} s{reason}') from None
            try:
                self._client.wait_for_workers(1, timeout=WORKER_WAIT)
            except (TimeoutError, OSError):
                self.close()
                raise ParallelError(f'the Dask scheduler at {self.scheduler} has no workers '
                                    f'(none joined within {WORKER_WAIT:g} s)') from None
        else:
            from distributed import LocalCluster
            dashboard = None
            if self.dashboard:
                import importlib.util
                if importlib.util.find_spec('bokeh') is None:
                    raise ParallelError('--dashboard needs bokeh (pip install bokeh)')
                dashboard = '127.0.0.1:0'
            try:
                with _workers_ignore_ctrl_c(), dask.config.set(LOCAL_WORKER_ENVIRONMENT):
                    self._cluster = LocalCluster(
                        n_workers=self.workers, threads_per_worker=1, processes=True,
                        host='127.0.0.1', scheduler_port=0,
                        # the scheduler's HTTP server (health, metrics; the dashboard
                        # with --dashboard) on a free port of 127.0.0.1 as well
                        dashboard_address=dashboard or '127.0.0.1:0',
                        scheduler_kwargs={'dashboard': bool(self.dashboard)},
                        silence_logs=logging.CRITICAL)
            except (RuntimeError, OSError, TimeoutError) as err:
                raise ParallelError(f'cannot start a local Dask cluster of {self.workers} '
                                    f'processes: {" ".join(str(err).split())}') from None
            self._client = Client(self._cluster, set_as_default=False, direct_to_workers=True)
            if self.dashboard and not self.quiet:
                import sys
                print(f'Dask dashboard: {self._client.dashboard_link}', file=sys.stderr)
        self.check_versions()

    def check_versions(self) -> None:
        """Raise ParallelError unless every worker runs the ddmr_twin version of this one."""
        import ddmr_twin
        versions = self._client.run(eval, _VERSION_EXPRESSION)
        missing = sorted(w for w, v in versions.items() if not v)
        other = sorted(f'{w} ({v})' for w, v in versions.items()
                       if v and v != ddmr_twin.__version__)
        if missing or other:
            where = self.scheduler or 'the local cluster'
            self.close()
            if missing:
                raise ParallelError(f'the Dask workers {", ".join(missing)} of {where} '
                                    'cannot import ddmr_twin: install it there (the same '
                                    f'version, {ddmr_twin.__version__})')
            raise ParallelError(f'the Dask workers {", ".join(other)} of {where} run '
                                'another version of ddmr_twin than this one '
                                f'({ddmr_twin.__version__}): install the same on all')

    def worker_addresses(self) -> list:
        """Addresses of the workers, sorted (each runs one thread per task slot)."""
        client = self.client            # first: it reports a missing Dask
        return sorted(client.scheduler_info(n_workers=-1)['workers']) \
            if _accepts_n_workers() else sorted(client.scheduler_info()['workers'])

    def slots(self) -> int:
        """Tasks the cluster runs at once (the threads of all workers)."""
        if not self.distributed:
            return 1
        return max(1, sum(self.client.nthreads().values()))

    # --- work ----------------------------------------------------------------------------

    def submit(self, function: Callable, *args, **kwargs):
        """``client.submit`` (never pure: every call runs), remembered for cancelling."""
        kwargs.setdefault('pure', False)
        future = self.client.submit(function, *args, **kwargs)
        with self._tracking:
            self._futures.add(future)
        return future

    def gather(self, futures: Sequence, release: bool = True) -> list:
        """Results of ``futures`` in order; Ctrl-C cancels all work; a lost worker: error."""
        from distributed.scheduler import KilledWorker
        futures = list(futures)
        try:
            return self.client.gather(futures)
        except KilledWorker as err:
            self.cancel(futures)
            task = err.args[0] if err.args else 'a task'
            raise ParallelError(f'the Dask workers running {task} died repeatedly (out of '
                                'memory, or killed)') from None
        except Exception:
            self.cancel(futures)        # a task failed: the rest of this round is moot
            raise
        except BaseException:
            self.cancel()               # Ctrl-C: all the work of this command
            raise
        finally:
            if release:
                self.forget(futures)

    def forget(self, futures: Sequence) -> None:
        """Stop tracking ``futures`` (their results on the workers are released)."""
        with self._tracking:
            for future in futures:
                self._futures.discard(future)

    def map(self, function: Callable, tasks: Sequence[tuple],  # noqa: A003 - as Client.map
            progress: Callable[[int, int], None] | None = None,
            sizes: Sequence[int] | None = None) -> list:
        """
        ``[function(*task) for task in tasks]``, on the workers or in this process.

        ``progress(done, total)`` follows the tasks as they finish (``sizes``: what each
        task counts, default 1).
        """
        sizes = list(sizes) if sizes is not None else [1] * len(tasks)
        total = sum(sizes)
        done = 0
        if progress:
            progress(0, total)
        if not self.distributed:
            out = []
            for task, size in zip(tasks, sizes):
                out.append(function(*task))
                done += size
                if progress:
                    progress(done, total)
            return out
        from distributed import as_completed
        futures = [self.submit(function, *task) for task in tasks]
        index = {future.key: i for i, future in enumerate(futures)}
        out: list = [None] * len(tasks)
        try:
            for future in as_completed(futures, loop=self.client.loop):
                i = index[future.key]
                out[i] = self.gather([future])[0]
                done += sizes[i]
                if progress:
                    progress(done, total)
        except BaseException:
            self.cancel()
            raise
        return out

    def cancel(self, futures: Sequence | None = None) -> None:
        """Cancel ``futures``, by default every future submitted through this executor."""
        if futures is None:
            with self._tracking:
                futures, self._futures = list(self._futures), set()
        else:
            futures = list(futures)
            self.forget(futures)
        if self._client is not None and futures:
            try:
                self._client.cancel(futures, force=True)
            except Exception:  # noqa: B902 - cancelling is best effort while shutting down
                pass

    def close(self) -> None:
        """Cancel outstanding work, close the client and a local cluster (idempotent)."""
        self.cancel()
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        _quiet_dask_logs()
        for thing in (client, cluster):
            if thing is not None:
                try:
                    thing.close(timeout=10)
                except Exception:  # noqa: B902 - already gone, or interrupted again
                    pass


class LoopbackCluster:
    """
    A ``dask scheduler`` and ``workers`` ``dask worker`` processes on 127.0.0.1 (free port).

    What a user's existing cluster is to ``--scheduler``, for the tests and the benchmarks:
    separate processes over TCP, one thread per worker, no nanny, no dashboard, listening on
    the loopback interface only. :meth:`add_worker` starts one more (a test then kills it);
    :meth:`stop` (or the end of a ``with`` block) ends them all: the workers first (a worker
    whose scheduler is gone retries for a while), then the scheduler.
    """

    def __init__(self, workers: int = 2) -> None:
        import socket
        with socket.socket() as s:
            s.bind(('127.0.0.1', 0))
            self.port = s.getsockname()[1]
        self.address = f'tcp://127.0.0.1:{self.port}'
        self.processes: list = []
        try:
            self.scheduler = self._start(['scheduler', '--host', '127.0.0.1', '--port',
                                          str(self.port), '--no-dashboard',
                                          '--dashboard-address', '127.0.0.1:0'])
            self.workers = [self.add_worker() for _ in range(workers)]
            self.wait_for(workers)
        except BaseException:
            self.stop()
            raise

    def _start(self, args):
        import subprocess
        import sys
        process = subprocess.Popen([sys.executable, '-m', 'dask', *args],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   start_new_session=True)
        self.processes.append(process)
        return process

    def add_worker(self):
        """Start one more worker process (one thread); returns its ``Popen``."""
        return self._start(['worker', self.address, '--host', '127.0.0.1', '--nthreads', '1',
                            '--no-nanny', '--no-dashboard', '--dashboard-address',
                            '127.0.0.1:0', '--death-timeout', '30'])

    def wait_for(self, count: int) -> None:
        """Wait until ``count`` workers are connected to the scheduler (at most 60 s)."""
        from distributed import Client
        with Client(self.address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(count, timeout=60)

    def stop(self) -> None:
        """End every process this cluster started (SIGTERM, then SIGKILL after 5 s)."""
        import signal
        import subprocess
        for process in self.processes[1:] + self.processes[:1]:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGTERM)
                try:
                    process.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    os.killpg(process.pid, signal.SIGKILL)
                    process.wait(timeout=10)

    def __enter__(self) -> 'LoopbackCluster':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


@contextlib.contextmanager
def _workers_ignore_ctrl_c():
    """
    Start processes that ignore SIGINT: Ctrl-C on a terminal is this process's to handle.

    A terminal sends SIGINT to the whole process group; the local workers would each print a
    KeyboardInterrupt traceback. An ignored signal stays ignored across the exec of a
    spawned worker (and Python and asyncio then install no handler of their own); this
    process cancels the work and closes the cluster, which stops them.
    """
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _accepts_n_workers() -> bool:
    import inspect
    from distributed import Client
    return 'n_workers' in inspect.signature(Client.scheduler_info).parameters


__all__ = ['add_arguments', 'default_workers', 'Executor', 'from_arguments', 'LoopbackCluster',
           'ParallelError', 'SCHEDULER_VARIABLE']
