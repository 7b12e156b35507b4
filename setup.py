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

"""ament_python packaging of ddmr_twin (the layout of ros2/examples minimal_publisher)."""

from glob import glob
import os

from setuptools import find_packages
from setuptools import setup

package_name = 'ddmr_twin'
here = os.path.dirname(os.path.abspath(__file__))


def share_files(pattern):
    """Return the files matching pattern, relative to this file (an empty list is fine)."""
    return sorted(os.path.relpath(path, here) for path in glob(os.path.join(here, pattern)))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(where=here, exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         share_files('config/*.yaml') + share_files('config/*.json')
         + share_files('config/*.urdf')),
        ('share/' + package_name + '/launch', share_files('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ddmr_twin developers',
    maintainer_email='maintainers@users.noreply.example',
    description='Digital twin of a differential-drive mobile robot with casters on slopes.',
    license='Apache-2.0',
    # colcon's pytest step finds pytest in extras_require['test'] (tests_require is deprecated
    # in setuptools and warns)
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'twin_node = ddmr_twin.twin_node:main',
            'ddmr_twin = ddmr_twin.cli:main',
        ],
    },
)
