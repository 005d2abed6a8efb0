"""One plant channel with its learner and a trial logger, parameters from a YAML file.

    ros2 launch ilc_nodes plant_learner_logger.launch.py plant:=printhead
    ros2 launch ilc_nodes plant_learner_logger.launch.py plant:=murd params_file:=my_murd.yaml

params_file defaults to share/ilc_nodes/config/<plant>.yaml, written from ilc_nodes.graph_spec
(copy it and edit the copy for your own runs: every key is a parameter the node declares, and
a node refuses unknown ones by name).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from ilc_nodes.graph_spec import config_graph


def nodes(context):
    plant = LaunchConfiguration("plant").perform(context)
    params_file = LaunchConfiguration("params_file").perform(context) or os.path.join(
        get_package_share_directory("ilc_nodes"), "config", f"{plant}.yaml")
    return [Node(**spec.launch_kwargs([params_file])) for spec in config_graph(plant)]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument("plant", default_value="printhead"),
                              DeclareLaunchArgument("params_file", default_value=""),
                              OpaqueFunction(function=nodes)])
