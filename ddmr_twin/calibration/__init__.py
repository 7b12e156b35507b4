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
Bag replay and offline calibration of the model (numpy/scipy; never imports rclpy).

* ``replay``: the node's hardware-mode estimates recomputed from a drive log (the node's
  own blocks); its output as the node publishes it is ``ddmr_twin.ros.replay_output``.
* The fit, bottom up: ``dataset`` (a log resampled, smoothed and masked; the inverse pass;
  :class:`FitOptions`), ``parameters`` (the fitted keys and their ranges), ``residuals``
  (inverse and forward method), ``problem`` (all datasets as one least-squares problem
  and its batched Jacobian), ``excitation`` (is there enough motion for the keys?),
  ``solver`` (the robust solve, the sandwich covariance, what is not identified) and
  ``fit`` (:func:`~ddmr_twin.calibration.fit.calibrate`, the results; it re-exports the
  names above).
* ``remote``: the prepared bags kept on Dask workers (:mod:`ddmr_twin.parallel`), the same
  problem evaluated there; ``synthetic``: drives with a known truth, for tests and
  benchmarks.
* ``robot_file`` writes the calibrated values back into the robot YAML text (after
  replaying them); ``report`` draws the fit (matplotlib, lazily).
* Commands: ``cli`` (``calibrate``), ``fleet`` (``calibrate-fleet``), their shared options
  in ``options``; ``bag``: the calibration's names for :mod:`ddmr_twin.recording`'s bag
  reading.
"""
