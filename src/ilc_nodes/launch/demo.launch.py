"""The `ilc demo` graph on a full ROS 2 install: trial logger, pulse server, learner(s), plant(s).

    ros2 launch ilc_nodes demo.launch.py plant:=printhead trials:=10 log:=ilc_log

Arguments: plant (printhead | ejet | murd | inkjet | lag | ...), law ('' = the plant's default),
trials, seed, log (folder of the bag and the learners' state files), law_options (JSON),
pulse_server (true | false). The nodes and their parameters come from
ilc_nodes.graph_spec.demo_graph, the same description `ilc demo` starts.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from ilc_nodes.graph_spec import demo_graph

ARGUMENTS = {"plant": "printhead", "law": "", "trials": "10", "seed": "0", "log": "ilc_log",
             "law_options": "{}", "pulse_server": "true"}


def nodes(context):
    value = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS}
    graph = demo_graph(value["plant"], value["law"], int(value["trials"]), value["log"], seed=int(value["seed"]),
                       law_options=value["law_options"], pulse_server=value["pulse_server"].lower() == "true")
    return [Node(**spec.launch_kwargs()) for spec in graph]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(k, default_value=v) for k, v in ARGUMENTS.items()]
                             + [OpaqueFunction(function=nodes)])
