"""bcr_hop_planner: online 3D hopping motion planning for bipeds by enhanced BCR.

Implements T. Sugihara and Y. Nakamura, "Enhancement of Boundary Condition Relaxation Method
for 3D Hopping Motion Planning of Biped Robots". The core (planner, robot model, IK) is pure
numpy/pinocchio and never imports ROS; :mod:`bcr_hop_planner.ros.node` is the rclpy adapter.
"""

from bcr_hop_planner.exceptions import (
    BagError,
    BcrError,
    ConfigError,
    IkError,
    InfeasibleGoal,
    ModelError,
)

__version__ = '0.1.0'

__all__ = [
    'BagError',
    'BcrError',
    'ConfigError',
    'IkError',
    'InfeasibleGoal',
    'ModelError',
    '__version__',
]
