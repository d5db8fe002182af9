"""ament_python package setup for bcr_hop_planner (works with pip and with colcon)."""

from glob import glob
import os
import sys

from setuptools import find_packages, setup

package_name = 'bcr_hop_planner'


def _files(pattern: str) -> list[str]:
    return sorted(path for path in glob(pattern) if os.path.isfile(path))


# `ros2 run` looks for <prefix>/lib/bcr_hop_planner/planner_node. colcon runs `setup.py install`
# (or `develop`), which honours setup.cfg's install_scripts and puts the console script there;
# pip builds a wheel, whose console scripts always land in <prefix>/bin, so for pip a small
# wrapper is shipped as a data file into lib/bcr_hop_planner/ (it execs ../../bin/planner_node).
_SETUP_PY_INSTALL = any(command in ('install', 'develop') for command in sys.argv[1:])
_LIB_WRAPPER = [] if _SETUP_PY_INSTALL else [('lib/' + package_name, ['scripts/planner_node'])]


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['py.typed', 'data/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _files('config/*.yaml')),
        ('share/' + package_name + '/launch', _files('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', _files('bcr_hop_planner/data/*.urdf')),
        ('share/' + package_name + '/msg_docs', _files('msg_docs/*.md')),
        *_LIB_WRAPPER,
    ],
    python_requires='>=3.10',
    # Kept to what a ROS install lacks: pinocchio and rclpy come from the ROS install there
    # (ros-jazzy-pinocchio, rclpy); on a plain machine the `ros` extra brings them from PyPI.
    install_requires=[
        'numpy', 'scipy', 'pyyaml', 'osqp>=1.0', 'rosbags>=0.10', 'mcap', 'matplotlib',
    ],
    extras_require={
        'ros': [
            'pin>=3.0',
            'ros-jazzy-rclpy',
            'ros-jazzy-common-interfaces',
            'ros-jazzy-rmw-fastrtps-cpp',
            'ros-jazzy-std-srvs',
            'ros-jazzy-rosgraph-msgs',
            'ros-jazzy-ament-index-python',
        ],
        'test': [
            'pytest',
            'wheel',  # the install-layout test builds a wheel without build isolation
            'hypothesis',
            'ruff',
            'pin-pink',
            'daqp',  # benchmarks/bench_ik.py: Pink's fastest QP backend
            'example-robot-data',
            'colcon-common-extensions',
        ],
        'sim': ['mujoco', 'pillow'],
    },
    zip_safe=True,
    maintainer='bcr_hop_planner maintainers',
    maintainer_email='maintainers@bcr-hop-planner.invalid',
    description='Online 3D hopping motion planning for bipeds by enhanced BCR (ROS 2 Jazzy).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'planner_node = bcr_hop_planner.ros.node:main',
            'bcr-hop = bcr_hop_planner.cli.main:main',
        ],
    },
)
