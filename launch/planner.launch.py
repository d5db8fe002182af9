"""Start ``planner_node`` (Jazzy launch API).

Arguments:
    params_file: parameters YAML (default: the installed ``config/planner.yaml``).
    urdf_path: URDF of the robot; empty keeps the params file's value (the shipped robot when
        it sets none).
    use_sim_time: ``true`` to run in lockstep with ``/clock``.
    namespace: namespace of the node and its topics (one per robot).
    node_name: name of the node (default ``planner_node``).

Example::

    ros2 launch bcr_hop_planner planner.launch.py use_sim_time:=true namespace:=robot1
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """The launch description: the arguments above and one ``planner_node``."""
    params_file = LaunchConfiguration('params_file')
    urdf_path = LaunchConfiguration('urdf_path')
    use_sim_time = ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool)
    has_urdf = PythonExpression(["'", urdf_path, "' != ''"])
    common = dict(package='bcr_hop_planner', executable='planner_node',
                  name=LaunchConfiguration('node_name'),
                  namespace=LaunchConfiguration('namespace'), output='screen')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', description='parameters YAML of planner_node',
            default_value=PathJoinSubstitution(
                [FindPackageShare('bcr_hop_planner'), 'config', 'planner.yaml'])),
        DeclareLaunchArgument('urdf_path', default_value='',
                              description="robot URDF; empty keeps the params file's value"),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='run in lockstep with /clock'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node and its topics'),
        DeclareLaunchArgument('node_name', default_value='planner_node',
                              description='name of the node'),
        Node(**common, condition=IfCondition(has_urdf),
             parameters=[params_file, {'urdf_path': urdf_path, 'use_sim_time': use_sim_time}]),
        Node(**common, condition=UnlessCondition(has_urdf),
             parameters=[params_file, {'use_sim_time': use_sim_time}]),
    ])
