r"""Continuity of the COM reference at a hop start planned from an estimate.

BCR plans each hop from the measured COM state (``StartState.com``), which is not where the
published reference of the previous hop ended: a step in the published COM there is a step in
the joint commands (in the demo, a 0.2 mm / 0.03 m/s step at every hop boundary gave one tick
of Fz = -2.7 m g and 20 ms of ZMP outside the soles). The plan stays BCR from the estimate, and
its samples carry the offset to the old reference, faded out over ``duration_s``:

.. math::
    e(t) = (\Delta p + \Delta v\, t)\, \sigma(t / \tau),
    \quad \sigma(s) = 1 - (10 s^3 - 15 s^4 + 6 s^5)

so that the published position and velocity at t = 0 are the old reference's and from ``tau``
on the plan's; the acceleration stays bounded (it may step, as the ZMP may: the plan's relaxed
initial ZMP). Blending the acceleration too was measured worse: on the demo, a hop started
from rest then has its ZMP start under the COM and overshoot, 28 ms outside the soles.
The ZMP of a sample is recomputed from the blended COM with the plan's relation
``a_xy = w^2 (c_xy - zmp_xy)``, ``w^2 = (a_z + g) / (c_z - ground)``.

Only small offsets are blended (``HopParams.reference_blend_max_offset``, 1 mm, and
``_max_velocity``, 0.05 m/s): like the demo's, whose estimate is its reference extrapolated by
12 ms (0.2 mm, 0.036 m/s). A larger offset is taken as real and the reference steps onto the
estimate. Measured in MuJoCo (the node in the loop, 2026-12-21): there the estimate drifts from
the reference hop after hop (the landing feet are planned, not measured: -0.3, -0.7, -1.4,
-2.9, ... -10.7 mm over 12 random hops when every offset is blended), and the step resets it.
Blending every offset: the six-hop push run lands within 7.5 mm (1.7-3.4 mm with the step),
20 random hops with 2 pushes land up to 17.7 mm off; the published motion of the demo with
the step: one tick of Fz = -2.7 m g and 20 ms of ZMP outside the soles per hop boundary.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import as_vector, ComState, HopParams
from bcr_hop_planner.planning.feet import blend as quintic_blend
from bcr_hop_planner.planning.horizontal import polygon_halfplanes


@dataclass(frozen=True)
class ReferenceBlend:
    """The offset (old reference - plan) at t = 0 and the time over which it fades out.

    Attributes:
        position_offset: Delta p, world frame [m], (3,).
        velocity_offset: Delta v [m/s], (3,).
        duration_s: tau [s], > 0.
    """

    position_offset: np.ndarray
    velocity_offset: np.ndarray
    duration_s: float

    def __post_init__(self) -> None:
        """Validate (finite vectors, duration > 0) and freeze."""
        for name in ('position_offset', 'velocity_offset'):
            object.__setattr__(self, name, as_vector(name, getattr(self, name), 3))
        duration = float(self.duration_s)
        if not math.isfinite(duration) or duration <= 0.0:
            raise ConfigError(f'blend duration_s must be finite and > 0 s, got {duration}')
        object.__setattr__(self, 'duration_s', duration)

    def offset(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(e, e', e'')`` at ``t`` [s] (zeros from ``duration_s`` on)."""
        tau = self.duration_s
        if t >= tau:
            zero = np.zeros(3)
            return zero, zero.copy(), zero.copy()
        rise, d_rise, dd_rise = quintic_blend(max(t, 0.0) / tau)
        sigma, d_sigma, dd_sigma = 1.0 - rise, -d_rise / tau, -dd_rise / (tau * tau)
        poly = self.position_offset + self.velocity_offset * max(t, 0.0)
        velocity = self.velocity_offset
        return (poly * sigma, velocity * sigma + poly * d_sigma,
                2.0 * velocity * d_sigma + poly * dd_sigma)


def blend_com(com: tuple, blend: ReferenceBlend, t: float, ground_z: float,
              gravity: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, Optional[np.ndarray]]:
    """The plan's COM ``(p, v, a)`` at ``t`` with the blend's offset added, and its ZMP.

    Args:
        com: The plan's COM position [m], velocity [m/s], acceleration [m/s^2] at ``t``.
        blend: The offset to add.
        t: Time since the hop start [s].
        ground_z: Ground height under the support [m].
        gravity: g [m/s^2].

    Returns:
        ``(position, velocity, acceleration, zmp_xy)``; ``zmp_xy`` from the plan's relation
        ``a_xy = w^2 (c_xy - zmp_xy)``, or None where ``w^2 <= 0`` (no vertical force).
    """
    e, de, dde = blend.offset(t)
    position = np.asarray(com[0], dtype=float) + e
    velocity = np.asarray(com[1], dtype=float) + de
    acceleration = np.asarray(com[2], dtype=float) + dde
    w2 = (acceleration[2] + gravity) / max(position[2] - ground_z, 1e-9)
    zmp_xy = position[:2] - acceleration[:2] / w2 if w2 > 0.0 else None
    return position, velocity, acceleration, zmp_xy


#: Lengthening factors of ``HopParams.reference_blend`` tried until the blended ZMP stays
#: inside the take-off soles (each capped at T1), and the instants checked per try.
BLEND_STRETCHES = (1.0, 1.5, 2.0, 3.0)
BLEND_CHECKS = 20


def fit_reference_blend(reference: ComState, position: np.ndarray, velocity: np.ndarray,
                        params: HopParams, polygon: np.ndarray,
                        zmp_of: Callable[[ReferenceBlend, float], np.ndarray]
                        ) -> Optional[ReferenceBlend]:
    """The blend from a plan starting at ``(position, velocity)`` to ``reference``.

    Args:
        reference: Where the published reference is at the hop start.
        position: The plan's COM at t = 0 [m].
        velocity: The plan's COM velocity at t = 0 [m/s].
        params: The hop's parameters (``reference_blend``, ``T1``).
        polygon: The take-off support polygon (CCW, (N, 2)) [m].
        zmp_of: ``zmp_of(blend, t)``: the blended sample's ZMP (x, y) at ``t`` [m].

    Returns:
        None when the offset is zero, ``params.reference_blend`` is 0, or the offset is
        larger than ``reference_blend_max_offset`` / ``_max_velocity``; else the shortest
        ``reference_blend * stretch`` (capped at T1) whose ZMP stays inside ``polygon`` on
        ``BLEND_CHECKS`` instants, or the one of duration T1.
    """
    offsets = (reference.position_in_world - position, reference.velocity_in_world - velocity)
    if params.reference_blend <= 0.0 or not any(np.any(o) for o in offsets):
        return None
    if (np.linalg.norm(offsets[0]) > params.reference_blend_max_offset
            or np.linalg.norm(offsets[1]) > params.reference_blend_max_velocity):
        return None  # a real deviation: the reference steps onto the estimate
    normals, bounds = polygon_halfplanes(polygon, 0.0)
    blend = None
    for stretch in BLEND_STRETCHES:
        duration = min(params.reference_blend * stretch, params.T1)
        blend = ReferenceBlend(*offsets, duration)
        if all(np.all(normals @ zmp_of(blend, t)[:2] <= bounds)
               for t in np.linspace(0.0, duration, BLEND_CHECKS, endpoint=False)):
            break
        if duration >= params.T1:
            break
    return blend


__all__ = ['BLEND_CHECKS', 'BLEND_STRETCHES', 'ReferenceBlend', 'blend_com',
           'fit_reference_blend']
