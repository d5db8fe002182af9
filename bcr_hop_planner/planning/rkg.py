"""Runge-Kutta-Gill re-integration of eq. 4 with the time-varying w^2(t) (Sec. II-D).

Gill's fourth-order method (Butcher tableau with sqrt(2)-based coefficients)::

    k1 = h f(t, y)
    k2 = h f(t + h/2, y + k1/2)
    k3 = h f(t + h/2, y + (sqrt2 - 1)/2 k1 + (1 - sqrt2/2) k2)
    k4 = h f(t + h, y - sqrt2/2 k2 + (1 + sqrt2/2) k3)
    y+ = y + (k1 + (2 - sqrt2) k2 + (2 + sqrt2) k3 + k4) / 6

:func:`rkg_integrate` is the plain method for any ``f`` (reference and tests). The planner uses
:func:`support_phase_maps`: eq. 4, ``x'' = w^2(t) (x - xZ(t))`` with
``xZ(t) = p (1 - e(t)) + r e(t)``, is linear in the augmented state ``(x, v, p, r)``, so one
Gill step is a 4x4 matrix ``S_n``, built for all steps at once with numpy, and the state at
every grid point is a prefix product ``P_n = S_{n-1} ... S_0`` applied to the initial state.
The prefix products are computed by a blocked log-depth scan. Because x and y share w^2(t)
and e(t), the same maps serve both axes, and the end state is an affine function of the ZMP
parameters, which the landing correction uses without integrating again.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

SQRT2 = math.sqrt(2.0)
A31 = (SQRT2 - 1.0) / 2.0
A32 = 1.0 - SQRT2 / 2.0
A42 = -SQRT2 / 2.0
A43 = 1.0 + SQRT2 / 2.0
B2 = (2.0 - SQRT2) / 6.0
B3 = (2.0 + SQRT2) / 6.0


def rkg_integrate(f: Callable[[float, np.ndarray], np.ndarray], t_grid: np.ndarray,
                  y0: np.ndarray) -> np.ndarray:
    """Integrate y' = f(t, y) with Runge-Kutta-Gill on the given grid.

    Args:
        f: Right-hand side.
        t_grid: Increasing times [s]; each interval is one step.
        y0: State at t_grid[0].

    Returns:
        States at every grid time, shape (len(t_grid), len(y0)).
    """
    y = np.array(y0, dtype=float)
    out = np.empty((len(t_grid), y.size))
    out[0] = y
    for n in range(len(t_grid) - 1):
        t = float(t_grid[n])
        h = float(t_grid[n + 1]) - t
        k1 = h * f(t, y)
        k2 = h * f(t + 0.5 * h, y + 0.5 * k1)
        k3 = h * f(t + 0.5 * h, y + A31 * k1 + A32 * k2)
        k4 = h * f(t + h, y + A42 * k2 + A43 * k3)
        y = y + k1 / 6.0 + B2 * k2 + B3 * k3 + k4 / 6.0
        out[n + 1] = y
    return out


def _system_matrices(w2: np.ndarray, e: np.ndarray) -> np.ndarray:
    """A(t) of the augmented state (x, v, p, r) for arrays of w^2 and e, shape (..., 4, 4)."""
    a = np.zeros(w2.shape + (4, 4))
    a[..., 0, 1] = 1.0
    a[..., 1, 0] = w2
    a[..., 1, 2] = -w2 * (1.0 - e)
    a[..., 1, 3] = -w2 * e
    return a


def support_phase_maps(t_grid: np.ndarray, w2: Callable[[np.ndarray], np.ndarray],
                       e: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """Return the prefix products P_n (len(t_grid), 4, 4) of the Gill step matrices.

    ``P_n @ (x0, v0, p, r)`` is the Gill solution at ``t_grid[n]`` of
    ``x'' = w2(t) (x - p (1 - e(t)) - r e(t))`` started at ``t_grid[0]``.

    Args:
        t_grid: Step boundaries [s] (uniform or not).
        w2: Vectorised w^2(t) [1/s^2].
        e: Vectorised ZMP blending function e(t) [-].
    """
    t = np.asarray(t_grid, dtype=float)
    h = np.diff(t)
    tm = t[:-1] + 0.5 * h
    half = np.empty(2 * t.size - 1)
    half[0::2] = t
    half[1::2] = tm
    return gill_prefix_maps(h, w2(half), e(half))


def gill_prefix_maps(h, w2_half: np.ndarray, e_half: np.ndarray) -> np.ndarray:
    """Return the prefix products P_n of the Gill step matrices from half-step samples.

    Several independent phases can be processed in one call (leading batch dimensions).

    Args:
        h: Step size [s]: a scalar, one per batch entry (shape of the batch dims), or one per
            step (shape (..., N)).
        w2_half: w^2 at t_0, t_0 + h/2, t_1, ..., t_N, shape (..., 2N + 1) [1/s^2].
        e_half: e(t) at the same times [-].

    Returns:
        Array (..., N + 1, 4, 4) with ``P_0 = I``.
    """
    w2_half = np.asarray(w2_half, dtype=float)
    batch = w2_half.shape[:-1]
    hh = np.asarray(h, dtype=float)
    if hh.ndim == len(batch):  # one step size per phase
        hh = hh.reshape(batch + (1, 1, 1))
    else:  # one step size per step
        hh = hh.reshape(hh.shape + (1, 1))
    mats = _system_matrices(w2_half, np.asarray(e_half, dtype=float))
    a1 = mats[..., 0:-1:2, :, :] * hh
    a2 = mats[..., 1::2, :, :] * hh
    a4 = mats[..., 2::2, :, :] * hh
    eye = np.eye(4)
    k1 = a1
    k2 = a2 @ (eye + 0.5 * k1)
    k3 = a2 @ (eye + A31 * k1 + A32 * k2)
    k4 = a4 @ (eye + A42 * k2 + A43 * k3)
    steps = eye + k1 / 6.0 + B2 * k2 + B3 * k3 + k4 / 6.0
    n = steps.shape[-3]
    prefix = _prefix_products(steps)
    out = np.empty(batch + (n + 1, 4, 4))
    out[..., 0, :, :] = eye
    out[..., 1:, :, :] = prefix
    return out


def _scan(mats: np.ndarray) -> np.ndarray:
    """Inclusive Hillis-Steele scan along axis -3 in place: mats[k] <- mats[k] ... mats[0]."""
    offset = 1
    n = mats.shape[-3]
    while offset < n:
        mats[..., offset:, :, :] = mats[..., offset:, :, :] @ mats[..., :-offset, :, :]
        offset *= 2
    return mats


def _prefix_products(steps: np.ndarray) -> np.ndarray:
    """Return S_k ... S_0 for every k (axis -3), by a blocked two-level scan.

    The steps are split into about sqrt(N) blocks (padded with identities), scanned inside
    each block, the block totals scanned, and each block multiplied by the product of the
    blocks before it: about 2 log2(sqrt(N)) + 1 batched 4x4 products instead of log2(N) on
    full-length arrays.
    """
    batch = steps.shape[:-3]
    n = steps.shape[-3]
    size = max(1, int(math.ceil(math.sqrt(n))))
    blocks = -(-n // size)
    padded = np.empty(batch + (blocks * size, 4, 4))
    padded[..., :n, :, :] = steps
    padded[..., n:, :, :] = np.eye(4)
    grid = _scan(padded.reshape(batch + (blocks, size, 4, 4)))
    totals = _scan(grid[..., -1, :, :].copy())
    grid[..., 1:, :, :, :] = grid[..., 1:, :, :, :] @ totals[..., :-1, None, :, :]
    return grid.reshape(batch + (blocks * size, 4, 4))[..., :n, :, :]
