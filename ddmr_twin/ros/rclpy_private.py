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
The private parts of rclpy (Jazzy) this package uses, each behind one function.

rclpy has no public API for these; when a release renames or removes one, the function
here raises :class:`RclpyPrivateApiError` naming it (and ``test_rclpy_private.py`` fails)
instead of the node misbehaving quietly:

* ``Node._parameter_overrides``: the ``-p`` and ``--params-file`` values before their
  parameters are declared (the node coerces integers for float parameters and declares the
  ``robot.*`` tree from them);
* ``Node._parameters``: every declared parameter (the ``robot.*`` tree, a bag's metadata);
* ``rclpy.impl.implementation_singleton.rclpy_implementation``: the C extension (the
  ``cmd_vel`` thread's own wait set, ``RCLError`` of a refused lifecycle transition);
* ``LifecycleNode._service_change_state`` and ``_state_machine``: the ``~/change_state``
  service and the current state's label (invalid transitions are refused, not raised).
"""

from __future__ import annotations


class RclpyPrivateApiError(RuntimeError):
    """rclpy no longer has a private attribute this package relies on."""


def _attribute(owner, name: str):
    try:
        return getattr(owner, name)
    except AttributeError:
        raise RclpyPrivateApiError(
            f'rclpy changed: {type(owner).__name__}.{name} is gone (ddmr_twin.ros.'
            'rclpy_private needs updating for this rclpy)') from None


def parameter_overrides(node) -> dict:
    """Return ``node``'s parameter overrides (name -> Parameter; a live, mutable dict)."""
    overrides = _attribute(node, '_parameter_overrides')
    if not isinstance(overrides, dict):
        raise RclpyPrivateApiError('rclpy changed: Node._parameter_overrides is not a dict')
    return overrides


def declared_parameters(node) -> dict:
    """Return ``node``'s declared parameters (name -> Parameter; do not modify)."""
    parameters = _attribute(node, '_parameters')
    if not isinstance(parameters, dict):
        raise RclpyPrivateApiError('rclpy changed: Node._parameters is not a dict')
    return parameters


def rclpy_implementation():
    """Return rclpy's C extension module (``_rclpy``: WaitSet, RCLError, ...)."""
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation as module
    except ImportError as err:
        raise RclpyPrivateApiError(f'rclpy changed: {err}') from None
    for name in ('WaitSet', 'RCLError'):
        _attribute(module, name)
    return module


def change_state_service(node):
    """Return the ``~/change_state`` service of a lifecycle node (its callback replaceable)."""
    service = _attribute(node, '_service_change_state')
    _attribute(service, 'callback')
    return service


def lifecycle_state_label(node) -> str:
    """Return the label of a lifecycle node's current state ('unconfigured', 'active')."""
    return _attribute(node, '_state_machine').current_state[1]
