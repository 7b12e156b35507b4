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
The design studies of thesis Chapters 4-5 as commands (``python -m ddmr_twin study``).

One module per study, each a plain function that returns small result objects:
:mod:`.sensitivity` (Sec. 5.3.1), :mod:`.table` (sensitivity summary), :mod:`.compare_scale`
(Sec. 5.3.2), :mod:`.stability` and :mod:`.chassis` (Sec. 5.4), :mod:`.inertia` (Sec. 5.5),
:mod:`.case_study` (Sec. 5.6), :mod:`.caster_rig` (Sec. 4.1) and :mod:`.solidworks`
(Sec. 4.2). The command layer: :mod:`.cli` (the parser), :mod:`.sweep_commands` (the
many-case studies, on the executor of :mod:`ddmr_twin.parallel`),
:mod:`.experiment_commands` (the single experiments), :mod:`.command_output` (what they
print), files through :mod:`.common`, plots through :mod:`.plotting` (matplotlib only when
a plot is drawn).
"""
