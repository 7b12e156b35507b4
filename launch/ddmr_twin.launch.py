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
Launch the twin node with a robot preset.

``ros2 launch ddmr_twin ddmr_twin.launch.py robot:=nico_bot [namespace:=robot1]``
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('ddmr_twin'), 'config')
    robot = LaunchConfiguration('robot')
    return LaunchDescription([
        DeclareLaunchArgument('robot', default_value='archie_junior',
                              description='robot preset: a config/<robot>.yaml of ddmr_twin'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node and its topics'),
        Node(package='ddmr_twin', executable='twin_node', name='ddmr_twin',
             namespace=LaunchConfiguration('namespace'), output='screen',
             parameters=[PathJoinSubstitution([config, [robot, '.yaml']])]),
    ])
