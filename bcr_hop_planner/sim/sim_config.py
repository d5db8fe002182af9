"""Physics and actuator settings of the simulated robot, and their scaling to another robot.

:class:`SimConfig` is what :class:`~bcr_hop_planner.sim.mujoco_model.SimModel` compiles with;
:func:`scaled_sim_config` derives the PD gains of a robot other than the shipped one from its
URDF effort limits and its size (docs/robots.md, section 4).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from bcr_hop_planner.exceptions import ConfigError


#: Range of :attr:`SimConfig.gain_scale` (a servo 10 times softer or stiffer) [-].
MIN_GAIN_SCALE = 0.1
MAX_GAIN_SCALE = 10.0


@dataclass(frozen=True)
class SimConfig:
    """Physics and actuator settings of the simulated robot.

    Attributes:
        control_rate_hz: Controller rate: the actuator targets change at this rate [Hz].
        substeps: Physics steps per control period [-], >= 1.
        kp: Position gain of every joint actuator [N m/rad].
        kd: Velocity gain of every joint actuator [N m s/rad].
        armature: Rotor inertia added to every actuated joint [kg m^2].
        joint_damping: Passive viscous damping of every actuated joint [N m s/rad].
        effort_scale: The total actuator torque of a joint is clamped to effort_scale x its
            URDF effort limit [-]; 0 disables the limit.
        friction: Sliding friction coefficient sole/floor [-].
        torsional_friction: Torsional friction of the sole contacts [m].
        sole_thickness: Height of each sole box above the sole plane [m].
        contact_timeconst: Contact stiffness as MuJoCo solref time constant [s].
        contact_dampratio: Contact damping ratio (solref) [-].
        gravity: Gravity acceleration [m/s^2] (keep equal to HopParams.gravity).
        feedforward: Add inverse-dynamics feed-forward torques to the PD (see
            :mod:`bcr_hop_planner.sim.tracking`).
        ankle_kp: Position gain of the two joints nearest each sole (the ankle), so that a
            sole can comply and land flat [N m/rad]; 0: use ``kp``.
        ankle_kd: Velocity gain of the ankle joints [N m s/rad]; 0: use ``kd``.
        first_order_hold: Within a control period, move each position target along the
            period's velocity target (``q_k + v_k s`` at ``s`` seconds into the period), as a
            servo that interpolates its command stream does; False: hold ``q_k`` (a step
            every period, whose error ``v dt`` alone is 12 N m at 10 rad/s with kp 600).
        kp_per_effort: > 0: every joint's position gain is this times its URDF effort
            limit, replacing ``kp`` and the ankle gains [1/rad]; 0: uniform ``kp``.
        kd_per_kp: With ``kp_per_effort``: every joint's velocity gain is this times its
            position gain (a damping time constant) [s].
        gain_scale: Multiplies the position and the velocity gain of every joint, after
            ``kp``/``kd``, the ankle gains or ``kp_per_effort`` chose them: a stiffer (> 1) or
            softer (< 1) servo whose kd / kp stays the same [-], in
            [MIN_GAIN_SCALE, MAX_GAIN_SCALE].
        mujoco_default_contact: True: every contact parameter is MuJoCo's default (solref
            (0.02 s, 1), solimp (0.9, 0.95, 0.001, 0.5, 2), condim 3, pyramidal cone,
            impratio 1) instead of this model's (solref (``contact_timeconst``,
            ``contact_dampratio``), condim 4 with ``torsional_friction``, elliptic cone,
            impratio 10); the friction coefficient stays ``friction``.
    """

    control_rate_hz: float = 500.0
    substeps: int = 4
    kp: float = 600.0
    kd: float = 6.0
    armature: float = 0.005
    joint_damping: float = 0.05
    effort_scale: float = 1.0
    friction: float = 1.0
    torsional_friction: float = 0.005
    sole_thickness: float = 0.01
    contact_timeconst: float = 0.005
    contact_dampratio: float = 1.0
    gravity: float = 9.8
    feedforward: bool = True
    ankle_kp: float = 150.0
    ankle_kd: float = 3.75
    first_order_hold: bool = True
    kp_per_effort: float = 0.0
    kd_per_kp: float = 0.0
    gain_scale: float = 1.0
    mujoco_default_contact: bool = False

    def __post_init__(self) -> None:
        """Validate every field; raise ConfigError naming the first bad one."""
        for name in ('control_rate_hz', 'kp', 'sole_thickness', 'contact_timeconst',
                     'contact_dampratio', 'gravity', 'friction'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0.0:
                raise ConfigError(f'SimConfig.{name} must be finite and > 0, got {value!r}')
        for name in ('kd', 'armature', 'joint_damping', 'effort_scale', 'torsional_friction',
                     'ankle_kp', 'ankle_kd', 'kp_per_effort', 'kd_per_kp'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ConfigError(f'SimConfig.{name} must be finite and >= 0, got {value!r}')
        for name in ('first_order_hold', 'feedforward', 'mujoco_default_contact'):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ConfigError(f'SimConfig.{name} must be a bool, got '
                                  f'{getattr(self, name)!r}')
        scale = self.gain_scale
        if isinstance(scale, bool) or not isinstance(scale, (int, float, np.floating)) \
                or not MIN_GAIN_SCALE <= float(scale) <= MAX_GAIN_SCALE:
            raise ConfigError(f'SimConfig.gain_scale must be a number in [{MIN_GAIN_SCALE}, '
                              f'{MAX_GAIN_SCALE}], got {scale!r}')
        if isinstance(self.substeps, bool) or int(self.substeps) != self.substeps \
                or self.substeps < 1:
            raise ConfigError(f'SimConfig.substeps must be an integer >= 1, got {self.substeps!r}')
        if self.contact_timeconst < 2.0 * self.timestep:
            raise ConfigError(
                f'SimConfig.contact_timeconst={self.contact_timeconst} must be >= 2 physics '
                f'steps (timestep={self.timestep}); raise substeps or the time constant')

    @property
    def control_dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_rate_hz

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return self.control_dt / int(self.substeps)


#: Position gain per unit effort limit of :func:`scaled_sim_config`: the shipped robot's knee
#: (kp 600 N m/rad for 12 N m) [1/rad].
KP_PER_EFFORT = 50.0
#: Damping time constant kd / kp of the shipped robot (6 / 600) [s], at its size 0.54 m.
SHIPPED_KD_PER_KP = 0.01
SHIPPED_CHARACTERISTIC_LENGTH = 0.54


def scaled_sim_config(robot, config: Optional[SimConfig] = None) -> SimConfig:
    """PD gains for another robot than the shipped one, from its effort limits and size.

    Each joint's ``kp = KP_PER_EFFORT x effort limit`` (a joint saturates at the same
    position error, 1/50 rad, as the shipped robot's knee), ``kd = kd_per_kp x kp`` with
    ``kd_per_kp = 0.01 s x sqrt(l / 0.54 m)`` (``l``: the robot's characteristic length):
    dynamic similarity, times grow as the square root of the size. Everything else is
    ``config``'s.

    Args:
        robot: The ``RobotModel`` (its ``characteristic_length`` [m]).
        config: The settings to start from; default ``SimConfig()``.

    Returns:
        ``config`` with ``kp_per_effort`` and ``kd_per_kp`` set.
    """
    config = SimConfig() if config is None else config
    size = float(robot.characteristic_length) / SHIPPED_CHARACTERISTIC_LENGTH
    fields = dict(config.__dict__)
    fields.update(kp_per_effort=KP_PER_EFFORT,
                  kd_per_kp=SHIPPED_KD_PER_KP * math.sqrt(size))
    return SimConfig(**fields)
