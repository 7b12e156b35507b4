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
Optional numba: ``njit`` compiles where numba is installed and is the identity otherwise.

The compiled functions keep their plain-Python original as ``.py_func``; the benchmarks run
that original as the "straightforward per-step Python loop of the same equations".

The compile cache
-----------------
numba keeps compiled code in ``NUMBA_CACHE_DIR`` when it is set, else in ``__pycache__``
beside the sources, else in the user's cache folder (``~/.cache/numba``). Where none of
them can be written (a read-only install run by a user without a home folder), the
kernels are cached in ``<temp>/ddmr_twin-numba-<uid>`` instead (:data:`FALLBACK_CACHE`),
which lasts until the temporary folder is cleared. Which code a cache entry holds is keyed
by the content of the source file, so a changed source compiles again, once.

Three helpers let a caller avoid compiling where it cannot wait:

* :func:`is_cached`: whether a compiled function would load from memory or the cache;
* :func:`python_twin`: the same function as plain Python whose calls stay plain Python
  (never a compiled function, so never a compile), 50-100 times slower;
* :func:`compile_notice`: say once, on one line, when numba starts to compile.
"""

import hashlib
import os
import sys
import tempfile
import threading
import types

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get('DDMR_TWIN_DISABLE_NUMBA') == '1':
        raise ImportError('disabled by DDMR_TWIN_DISABLE_NUMBA')
    import numba
    from numba.core.registry import CPUDispatcher
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    numba = None
    CPUDispatcher = ()
    HAVE_NUMBA = False

# The floating-point liberties the kernels may take: fused multiply-add, x / y as x * (1 / y),
# no sign of zero. Not nnan / ninf (the divergence checks test isfinite), not reassoc (sums
# keep their order), not afn (exp, sqrt and atan2 stay exact): the results differ from
# strict IEEE order in the last bits only (the thesis-table and Solidworks tests hold to
# the same digits).
FASTMATH = frozenset({'contract', 'arcp', 'nsz'})
FALLBACK_CACHE = os.path.join(tempfile.gettempdir(), f'ddmr_twin-numba-{os.getuid()}')


def _compile(func, options):
    try:
        return numba.njit(**options)(func)
    except RuntimeError as err:
        if not options.get('cache') or 'no locator available' not in str(err):
            raise
    # no writable cache folder: a private one in the temporary folder, for this process and
    # the processes it starts (the background compiler of the node)
    os.makedirs(FALLBACK_CACHE, mode=0o700, exist_ok=True)
    numba.config.CACHE_DIR = FALLBACK_CACHE
    os.environ['NUMBA_CACHE_DIR'] = FALLBACK_CACHE
    return numba.njit(**options)(func)


def njit(*args, **kwargs):
    """Compile with numba (cached, no Python objects) or return the function unchanged."""
    options = {'cache': True, 'nogil': True, 'fastmath': set(FASTMATH),
               'error_model': 'numpy'}
    options.update(kwargs)

    def wrap(func):
        if not HAVE_NUMBA:
            func.py_func = func
            return func
        return _compile(func, options)

    if args and callable(args[0]):
        return wrap(args[0])
    return wrap


def is_compiled(function) -> bool:
    """Tell whether ``function`` is a numba-compiled function (False without numba)."""
    return HAVE_NUMBA and isinstance(function, CPUDispatcher)


def is_cached(function) -> bool:
    """
    Tell whether calling ``function`` would load compiled code rather than compile it.

    True when it has been compiled or loaded in this process, or when its cache index
    holds an entry for this source, this CPU and this numba. A plain function (no numba) is
    always "cached". A look-up that fails (numba's cache internals changed) answers False:
    the caller then takes the path that does not wait for a compile.
    """
    if not is_compiled(function):
        return True
    if function.overloads:
        return True
    try:
        cache = function._cache
        index = cache._cache_file._load_index()
        magic = function.targetctx.codegen().magic_tuple()
        code = hashlib.sha256(function.py_func.__code__.co_code).hexdigest()
        return any(key[1] == magic and key[2][0] == code for key in index)
    except Exception:  # noqa: B902 - private numba API: any failure means "not known"
        return False


# --- plain-Python twins ------------------------------------------------------------------
_twin_lock = threading.Lock()
_twin_modules: dict = {}
_twins: dict = {}          # id(compiled function) -> twin


def _twin_namespace(module_name: str) -> types.ModuleType:
    """Return a copy of module ``module_name`` whose compiled functions are Python twins."""
    twin = _twin_modules.get(module_name)
    if twin is not None:
        return twin
    original = sys.modules[module_name]
    twin = types.ModuleType(module_name, original.__doc__)
    _twin_modules[module_name] = twin         # before filling: modules may refer to each other
    namespace = twin.__dict__
    namespace.update(original.__dict__)
    for name, value in list(namespace.items()):
        namespace[name] = _twin_value(value)
    return twin


def _twin_value(value):
    if is_compiled(value):
        twin = _twins.get(id(value))
        if twin is None:
            func = value.py_func
            home = _twin_namespace(func.__module__)     # may make this twin on the way
            twin = _twins.get(id(value))
            if twin is None:
                twin = types.FunctionType(func.__code__, home.__dict__, func.__name__,
                                          func.__defaults__, func.__closure__)
                twin.__doc__ = func.__doc__
                twin.py_func = twin
                _twins[id(value)] = twin
        return twin
    if isinstance(value, types.ModuleType) and value.__name__.startswith('ddmr_twin.') \
            and any(is_compiled(v) for v in vars(value).values()):
        return _twin_namespace(value.__name__)
    return value


def python_twin(function):
    """
    Return ``function`` as plain Python that calls only plain Python.

    ``function.py_func`` would call the compiled functions it names (and so compile them);
    the twin runs in a copy of its module's namespace (and of the modules it uses) where
    every compiled function is replaced by its twin. Same equations, same results up to
    the last bits (see :data:`FASTMATH`), no numba involved. Without numba it is
    ``function`` itself.
    """
    if not is_compiled(function):
        return function
    with _twin_lock:
        return _twin_value(function)


def python_module(module: types.ModuleType) -> types.ModuleType:
    """Return a stand-in for ``module`` whose compiled functions are :func:`python_twin` s."""
    if not HAVE_NUMBA:
        return module
    with _twin_lock:
        return _twin_namespace(module.__name__)


# --- notice ------------------------------------------------------------------------------
class compile_notice:  # noqa: N801 - used like a function
    """
    Context manager: write ``text`` on one stderr line when numba starts to compile.

    Loading from the cache says nothing; a compile says it once however many functions it
    compiles. ``compiled`` tells afterwards whether anything was compiled.
    """

    def __init__(self, text: str, stream=None) -> None:
        self.text = text
        self.stream = stream
        self.compiled = False
        self._listener = None

    def _started(self) -> None:
        if not self.compiled:
            self.compiled = True
            stream = self.stream if self.stream is not None else sys.stderr
            try:
                stream.write(self.text + '\n')
                stream.flush()
            except (OSError, ValueError):
                pass

    def __enter__(self):
        if HAVE_NUMBA:
            from numba.core import event
            notice = self

            class _Listener(event.Listener):

                def on_start(self, event_):
                    notice._started()

                def on_end(self, event_):
                    pass

            self._listener = _Listener()
            event.register('numba:compile', self._listener)
        return self

    def __exit__(self, *exc) -> None:
        if self._listener is not None:
            from numba.core import event
            event.unregister('numba:compile', self._listener)
            self._listener = None
