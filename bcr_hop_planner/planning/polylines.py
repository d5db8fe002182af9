"""Plan display: the COM path and the ZMP points of a hop plan, sampled for markers."""

from __future__ import annotations

from typing import Any

import numpy as np

from bcr_hop_planner.exceptions import ConfigError


def plan_polylines(plan: Any, points: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Sample a hop plan for display: the COM path and the ZMP points of the support phases.

    Args:
        plan: A ``HopPlan``.
        points: Number of sample times over ``[0, plan.duration]``, >= 2.

    Returns:
        (COM positions (points, 3), ZMP positions (M, 3) where the ZMP is defined) [m].

    Raises:
        ConfigError: ``points < 2``.
    """
    sampler = PolylineSampler(plan, points)
    sampler.advance(points)
    return sampler.result()


class PolylineSampler:
    """:func:`plan_polylines` spread over several ticks (a few plan samples per tick).

    Sampling a whole hop at once costs a few ms, more than a 1 kHz tick; the node advances this
    by ``samples_per_tick`` every tick instead, so the trajectory markers appear a few ticks
    after the plan starts. Deterministic: it depends on the tick count only.

    Args:
        plan: A ``HopPlan``.
        points: Number of sample times over ``[0, plan.duration]``, >= 2.
    """

    def __init__(self, plan: Any, points: int = 60) -> None:
        if isinstance(points, bool) or not isinstance(points, int) or points < 2:
            raise ConfigError(f'points must be an integer >= 2, got {points=}')
        self.plan = plan
        self._times = np.linspace(0.0, float(plan.duration), points)
        self._next = 0
        self._com: list[np.ndarray] = []
        self._zmp: list[np.ndarray] = []

    @property
    def done(self) -> bool:
        """Whether every sample has been taken."""
        return self._next >= len(self._times)

    def advance(self, samples: int) -> bool:
        """Take up to ``samples`` more samples; return :attr:`done`."""
        stop = min(len(self._times), self._next + samples)
        for t in self._times[self._next:stop]:
            sample = self.plan.sample(float(t))
            self._com.append(sample.com_position_in_world)
            if sample.zmp_in_world is not None:
                self._zmp.append(sample.zmp_in_world)
        self._next = stop
        return self.done

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(COM (points, 3), ZMP (M, 3)) once :attr:`done` [m]."""
        return np.array(self._com).reshape(-1, 3), np.array(self._zmp).reshape(-1, 3)
