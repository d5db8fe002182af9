"""Hop sequences for the simulator: random goals within reach, drawn from a seed.

:func:`random_goals` draws each hop relative to the previous landing pose (the feet midpoint
and yaw the previous goal asked for): an in-place hop, a step, a turn, or a step with a turn.
The draw uses numpy's ``Generator`` (PCG64) seeded with the given seed, so a seed always gives
the same sequence. Pure numpy: no MuJoCo, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import HopGoal

#: The hop kinds of a random sequence, drawn with equal probability. The names are the ones
#: of the per-hop table (at most 10 characters).
RANDOM_KINDS = ('in place', 'step', 'turn', 'step+turn')


@dataclass(frozen=True)
class RandomGoalLimits:
    """How far one random hop goes from the previous landing pose.

    Where the defaults come from (measured on 2026-12-21 with the default ``HopParams`` and
    ``FootGeometry``):

    - **The planner** (``plan_hop`` from a standing start) accepts 76 mm forward or backward,
      108 mm diagonally and 118 mm sideways, with any yaw change up to
      ``HopParams.max_yaw_change`` (0.8 rad); ``plan_sequence`` plans 1000-hop random
      sequences drawn with these defaults (seeds 0-3) without a rejection, each hop ending
      at rest.
    - **The simulator** is the tighter limit: 0.04 m hops of every direction and a 0.3 rad
      turn pass (``bcr-hop sim --sequence sim``, the demo's turn), while a 0.05 m backward
      hop tilts 24 deg and fails (docs/sim.md). So the default step is 0.04 m and the turn
      0.25 rad, a margin below both measured passes.

    Attributes:
        max_distance: Largest horizontal distance of a step [m], > 0.
        min_distance: Smallest distance of a step, so that a step is not an in-place hop
            [m], in [0, max_distance].
        max_yaw_change: Largest yaw change of a turn [rad], > 0.
        min_yaw_change: Smallest yaw change of a turn [rad], in [0, max_yaw_change].
    """

    max_distance: float = 0.04
    min_distance: float = 0.01
    max_yaw_change: float = 0.25
    min_yaw_change: float = 0.05

    def __post_init__(self) -> None:
        """Validate."""
        for name in ('max_distance', 'min_distance', 'max_yaw_change', 'min_yaw_change'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f'RandomGoalLimits.{name} must be a finite number, got '
                                  f'{value!r}')
        if not 0.0 <= self.min_distance <= self.max_distance or not self.max_distance > 0.0:
            raise ConfigError(f'need 0 <= min_distance <= max_distance and max_distance > 0, '
                              f'got min_distance={self.min_distance}, '
                              f'max_distance={self.max_distance}')
        if not 0.0 <= self.min_yaw_change <= self.max_yaw_change \
                or not self.max_yaw_change > 0.0:
            raise ConfigError(f'need 0 <= min_yaw_change <= max_yaw_change and '
                              f'max_yaw_change > 0, got min_yaw_change={self.min_yaw_change}, '
                              f'max_yaw_change={self.max_yaw_change}')


def random_goals(count: int, seed: int, limits: RandomGoalLimits = RandomGoalLimits(),
                 start_midpoint_in_world: tuple[float, float] = (0.0, 0.0),
                 start_yaw: float = 0.0) -> list[tuple[str, HopGoal]]:
    """Draw ``count`` hops, each relative to the previous landing pose.

    Per hop: a kind from :data:`RANDOM_KINDS` (uniform); a step moves the feet midpoint by a
    distance uniform in ``[min_distance, max_distance]`` in a direction uniform in
    ``[-pi, pi)`` relative to the previous landing yaw; a turn changes the yaw by an amount
    uniform in ``[min_yaw_change, max_yaw_change]`` with a random sign. An in-place hop lands
    where it took off.

    Args:
        count: Number of hops, >= 0.
        seed: Seed of ``numpy.random.default_rng``, >= 0.
        limits: The reach of one hop.
        start_midpoint_in_world: Feet midpoint before the first hop (x, y) [m].
        start_yaw: Yaw before the first hop [rad].

    Returns:
        (kind, HopGoal) pairs with absolute landing poses.

    Raises:
        ConfigError: A negative count or seed.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ConfigError(f'count must be an integer >= 0, got {count=!r}')
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f'seed must be an integer >= 0, got {seed=!r}')
    rng = np.random.default_rng(seed)
    position = np.array(start_midpoint_in_world, dtype=float)
    yaw = float(start_yaw)
    goals = []
    for _ in range(count):
        kind = RANDOM_KINDS[int(rng.integers(len(RANDOM_KINDS)))]
        # every hop draws the same numbers, so that a kind never shifts the later draws
        distance = rng.uniform(limits.min_distance, limits.max_distance)
        direction = rng.uniform(-math.pi, math.pi)
        turn = rng.uniform(limits.min_yaw_change, limits.max_yaw_change) \
            * (1.0 if rng.integers(2) else -1.0)
        if kind in ('step', 'step+turn'):
            heading = yaw + direction
            position = position + distance * np.array([math.cos(heading), math.sin(heading)])
        if kind in ('turn', 'step+turn'):
            yaw = math.remainder(yaw + turn, 2.0 * math.pi)
        goals.append((kind, HopGoal(position.copy(), yaw=yaw)))
    return goals


__all__ = ['RANDOM_KINDS', 'RandomGoalLimits', 'random_goals']
