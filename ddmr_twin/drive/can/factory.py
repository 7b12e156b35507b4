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

"""The codec factory: the host codec of a drive's settings (below the codecs' users)."""

from __future__ import annotations

from ddmr_twin.drive.can.settings import CanSettings


def create_codec(settings: CanSettings):
    """Build the host codec of ``settings.protocol`` (its module imported now)."""
    if settings.protocol == 'odrive':
        from ddmr_twin.drive.can.odrive import OdriveCodec
        return OdriveCodec(settings.node_ids, settings.odrive_firmware,
                           settings.odrive_watchdog_endpoint)
    from ddmr_twin.drive.can.dbc import DbcCodec
    return DbcCodec(settings.dbc)
