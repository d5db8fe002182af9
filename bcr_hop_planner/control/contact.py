"""Measured contact of the soles: touchdown and lift-off from the feet's normal forces.

Humanoid landing controllers switch on the measured ground reaction force, not on the plan's
clock. :class:`ContactMonitor` takes the normal force of each sole (``Fz`` of a force-torque
sensor in the sole frame, z up, positive when the ground pushes) with its stamp, and says for
each sole whether it is on the ground, with hysteresis:

- a sole **touches** when ``Fz >= touchdown_fraction * m g``;
- it **leaves** when ``Fz <= liftoff_fraction * m g``;
- in between it keeps its state.

A sole whose last force is older than ``max_age_s`` is *unknown* (stale): the controller then
falls back to the plan's timing, as without sensors. Time is an argument (the tick time); no
clock is read. Forces must be finite (the ROS layer rejects NaN, stale and out-of-frame
messages with a reason before they get here).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from bcr_hop_planner.exceptions import ConfigError

SIDES = ('left', 'right')


@dataclass(frozen=True)
class ContactSettings:
    """Thresholds of :class:`ContactMonitor`.

    Attributes:
        touchdown_fraction: A sole touches at ``Fz >= touchdown_fraction * m g`` [-].
        liftoff_fraction: A sole leaves at ``Fz <= liftoff_fraction * m g`` [-], below
            ``touchdown_fraction``.
        max_age_s: A force older than this is stale and the sole's contact unknown [s], > 0.
        liftoff_grace_s: A planned lift-off that the forces do not show within this time after
            ``T1`` has failed [s], >= 0.
    """

    touchdown_fraction: float = 0.1
    liftoff_fraction: float = 0.03
    max_age_s: float = 0.02
    liftoff_grace_s: float = 0.03

    def __post_init__(self) -> None:
        """Check the ranges."""
        for name in ('touchdown_fraction', 'liftoff_fraction', 'max_age_s', 'liftoff_grace_s'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value >= 0.0):
                raise ConfigError(f'contact.{name} must be a finite number >= 0, got {value!r}')
        if not 0.0 < self.liftoff_fraction < self.touchdown_fraction <= 1.0:
            raise ConfigError(
                f'need 0 < contact.liftoff_fraction < contact.touchdown_fraction <= 1, got '
                f'{self.liftoff_fraction} and {self.touchdown_fraction}')
        if self.max_age_s <= 0.0:
            raise ConfigError(f'contact.max_age_s must be > 0 s, got {self.max_age_s}')


class ContactMonitor:
    """The contact state of both soles from their measured normal forces.

    Args:
        weight_n: The robot's weight m g [N], > 0.
        settings: Thresholds.
    """

    def __init__(self, weight_n: float, settings: ContactSettings = ContactSettings()) -> None:
        if not (math.isfinite(weight_n) and weight_n > 0.0):
            raise ConfigError(f'weight must be > 0 N, got {weight_n=}')
        self.settings = settings
        self.weight_n = float(weight_n)
        self._touching = {side: False for side in SIDES}
        self._stamp_s: dict[str, Optional[float]] = {side: None for side in SIDES}
        self._force_n = {side: math.nan for side in SIDES}
        self.samples = 0

    def push(self, side: str, stamp_s: float, force_z_n: float) -> None:
        """Take one measured normal force of a sole.

        Args:
            side: ``'left'`` or ``'right'``.
            stamp_s: Measurement time [s] (controller time).
            force_z_n: Normal force on the sole [N] (positive: the ground pushes).

        Raises:
            ConfigError: Unknown side, or a non-finite stamp or force.
        """
        if side not in SIDES:
            raise ConfigError(f'side must be one of {SIDES}, got {side!r}')
        if not (math.isfinite(stamp_s) and math.isfinite(force_z_n)):
            raise ConfigError(f'contact force and stamp must be finite, got {force_z_n=} at '
                              f'{stamp_s=}')
        last = self._stamp_s[side]
        if last is not None and stamp_s < last:
            return  # an older message arriving late changes nothing
        self._stamp_s[side] = float(stamp_s)
        self._force_n[side] = float(force_z_n)
        fraction = force_z_n / self.weight_n
        if fraction >= self.settings.touchdown_fraction:
            self._touching[side] = True
        elif fraction <= self.settings.liftoff_fraction:
            self._touching[side] = False
        self.samples += 1

    def fresh(self, t: float) -> bool:
        """Whether both soles have a force no older than ``max_age_s`` at time t [s]."""
        return all(stamp is not None and t - stamp <= self.settings.max_age_s
                   for stamp in self._stamp_s.values())

    def in_contact(self, side: str) -> bool:
        """Whether the sole is on the ground (by its last force, fresh or not)."""
        return self._touching[side]

    def any_contact(self, t: float) -> Optional[bool]:
        """At time t: whether a sole is on the ground; None when the forces are stale."""
        if not self.fresh(t):
            return None
        return any(self._touching.values())

    def both_off(self, t: float) -> Optional[bool]:
        """At time t: whether both soles have left the ground; None when stale."""
        if not self.fresh(t):
            return None
        return not any(self._touching.values())

    def force_n(self, side: str) -> float:
        """Last measured normal force of a sole [N] (NaN before the first)."""
        return self._force_n[side]
