"""The numbers of one plan: what ``HopPlan.report`` holds and ``bcr-hop plan --json`` prints."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlanReport:
    """The numbers of one plan (``bcr-hop plan --json``); tuples are (x, y).

    Attributes:
        xZ0: Relaxed ZMP at t = 0 of the uncorrected plan [m].
        xZT: Relaxed ZMP at T of the uncorrected plan [m].
        xT: Relaxed COM end position of the uncorrected plan [m].
        vT: Relaxed COM end velocity of the uncorrected plan [m/s].
        x1: COM at lift-off of the uncorrected BCR plan [m].
        v1: COM velocity at lift-off of the uncorrected BCR plan [m/s].
        xZ0_executed: ZMP at t = 0 of the executed (corrected) plan [m].
        xZT_executed: ZMP parameter xZT of the executed plan [m].
        desired_end: Desired COM end position [m].
        end_error_plan: xT of the uncorrected plan minus desired [m].
        end_error_rkg: Re-integrated COM at T (uncorrected) minus desired [m].
        end_error_corrected: Executed COM at T minus desired [m].
        end_velocity_error_rkg: Re-integrated velocity at T (uncorrected) minus desired [m/s].
        end_velocity_error_corrected: Executed velocity at T minus desired [m/s].
        min_fz_margin: min of z'' + g over both support phases [m/s^2] (< 0: pulling; 0 in
            the default mode, reached exactly at lift-off and landing).
        min_fz_away: min of z'' + g away from lift-off and landing (outside the
            ``fz_window`` windows) [m/s^2].
        min_zmp_margin: min distance of the executed ZMP inside the support polygon over both
            support phases [m] (< 0: outside).
        w0: Omega used in the take-off phase [1/s].
        wT: Omega used in the landing phase [1/s].
        used_qp: Whether OSQP was needed (constrained mode, closed form infeasible).
        correction_iterations: Landing-correction iterations done.
    """

    xZ0: tuple[float, float]
    xZT: tuple[float, float]
    xT: tuple[float, float]
    vT: tuple[float, float]
    x1: tuple[float, float]
    v1: tuple[float, float]
    xZ0_executed: tuple[float, float]
    xZT_executed: tuple[float, float]
    desired_end: tuple[float, float]
    end_error_plan: tuple[float, float]
    end_error_rkg: tuple[float, float]
    end_error_corrected: tuple[float, float]
    end_velocity_error_rkg: tuple[float, float]
    end_velocity_error_corrected: tuple[float, float]
    min_fz_margin: float
    min_fz_away: float
    min_zmp_margin: float
    w0: float
    wT: float
    used_qp: bool
    correction_iterations: int
