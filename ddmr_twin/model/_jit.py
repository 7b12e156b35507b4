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
"""

import os

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get('DDMR_TWIN_DISABLE_NUMBA') == '1':
        raise ImportError('disabled by DDMR_TWIN_DISABLE_NUMBA')
    import numba
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    numba = None
    HAVE_NUMBA = False


def njit(*args, **kwargs):
    """Compile with numba (cached, no Python objects) or return the function unchanged."""
    options = {'cache': True, 'nogil': True, 'fastmath': False, 'error_model': 'numpy'}
    options.update(kwargs)

    def wrap(func):
        if not HAVE_NUMBA:
            func.py_func = func
            return func
        return numba.njit(**options)(func)

    if args and callable(args[0]):
        return wrap(args[0])
    return wrap
