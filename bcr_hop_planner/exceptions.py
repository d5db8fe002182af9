"""One exception family for the whole package.

Every error the package raises on purpose derives from :class:`BcrError`, so a caller (the ROS
node, the CLI, a user's script) can catch one type and report its message, which always names
the offending value and, where there is one, the fix.
"""

from __future__ import annotations


class BcrError(Exception):
    """Root of every error raised by bcr_hop_planner."""


class ConfigError(BcrError, ValueError):
    """A parameter, start state or goal is malformed (NaN, out of range, inconsistent)."""


class InfeasibleGoal(BcrError):
    """The goal is well formed but no plan satisfies the physical constraints.

    Attributes:
        condition: Short machine-readable name of the violated condition.
        amount: By how much it is violated, in the condition's own unit (positive = violated).
        nearest_landing: For a goal out of reach: the reachable landing midpoint (x, y) [m]
            nearest to it on the ray from the take-off midpoint, or None.
    """

    def __init__(self, message: str, condition: str = '', amount: float = float('nan'),
                 nearest_landing: tuple[float, float] | None = None):
        """Store the message, the violated condition, its amount and the nearest landing."""
        super().__init__(message)
        self.condition = condition
        self.amount = amount
        self.nearest_landing = nearest_landing


class ModelError(BcrError):
    """A robot model (URDF, frame names, joint order) cannot be loaded or is inconsistent."""


class IkError(BcrError):
    """The inverse kinematics could not produce a valid configuration."""


class BagError(BcrError):
    """A rosbag2 bag cannot be read, written or compared."""
