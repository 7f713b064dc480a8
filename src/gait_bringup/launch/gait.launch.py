"""Launch the gait chain on a ROS 2 install with ros2launch: `ros2 launch gait_bringup gait.launch.py`.

Arguments: params_file (default: the package's config/gait.yaml), namespace, input_qos
(sensor_data | reliable), publish_urdf (true: robot_state_publisher turns /gait/joint_states into TF
with the package's URDF, if robot_state_publisher is installed).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory('gait_bringup')
    params = LaunchConfiguration('params_file')
    ns = LaunchConfiguration('namespace')
    qos = LaunchConfiguration('input_qos')
    common = [params, {'input_qos': qos}]
    with open(os.path.join(share, 'urdf', 'gait_walker.urdf')) as f:
        urdf = f.read()
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=os.path.join(share, 'config', 'gait.yaml')),
        DeclareLaunchArgument('namespace', default_value=''),
        DeclareLaunchArgument('input_qos', default_value='sensor_data'),
        DeclareLaunchArgument('publish_urdf', default_value='false'),
        Node(package='gait_tracker', executable='tracker', name='gait_tracker', namespace=ns, parameters=common),
        Node(package='gait_keyframes', executable='keyframes', name='gait_keyframes', namespace=ns,
             parameters=common),
        Node(package='gait_fitter', executable='fitter', name='gait_fitter', namespace=ns, parameters=common),
        Node(package='robot_state_publisher', executable='robot_state_publisher', namespace=ns,
             parameters=[{'robot_description': urdf}],
             remappings=[('joint_states', 'gait/joint_states')],
             condition=IfCondition(LaunchConfiguration('publish_urdf'))),
    ])
