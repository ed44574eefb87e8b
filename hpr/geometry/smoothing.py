"""Smoothing of pose trajectories: a penalised least-squares (Whittaker) smoother.

A trajectory ``y`` of T frames is replaced by the ``x`` that minimises
``sum_t |x_t - y_t|^2 + lam * sum_t |x_{t+1} - 2 x_t + x_{t-1}|^2``, the discrete
form of a cubic smoothing spline (E. T. Whittaker, "On a new method of graduation",
1923; P. H. C. Eilers, "A perfect smoother", Anal. Chem. 2003). It is one sparse
(pentadiagonal) linear solve, leaves straight-line motion unchanged, and damps a
frequency f (cycles per frame) by ``1 / (1 + lam (2 sin(pi f))^4)``, to half at
``sin(pi f) = lam^(-1/4) / 2``. :func:`gcv_strength` picks ``lam`` from the data by
generalised cross-validation, so a trajectory without noise is left nearly as it is
and a jittered one is smoothed about as much as its jitter asks: on benchmark v2's
split 0 under ``--noise estimator`` the hand's rotation got 18 to 560, against a
hand-tuned best of about 30 for the whole split (``reports/refine_diagnosis.md``).

Rotations are smoothed as unit quaternions made continuous over time (each on the
hemisphere of its predecessor's), then renormalised: for the few-degree errors of a
pose estimate this matches smoothing on the rotation group to second order.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

from hpr.geometry.rotations import matrix_to_quat_wxyz_np, quat_wxyz_to_matrix_np


def _second_difference_matrix(t: int) -> sparse.spmatrix:
    """The (T-2, T) matrix D of the roughness penalty, rows ``[1, -2, 1]``."""
    return sparse.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(t - 2, t))


def smooth_series(values: np.ndarray, lam: float | None) -> np.ndarray:
    """Whittaker-smoothed copy of a trajectory.

    Parameters
    ----------
    values : (T, ...) float
        One row per frame.
    lam : float or None
        Roughness penalty, >= 0 (0 returns a copy); None: the one :func:`gcv_strength`
        picks for ``values``.

    Returns
    -------
    (T, ...) float64
    """
    y = np.asarray(values, dtype=np.float64)
    t = y.shape[0]
    if lam is None:
        lam = gcv_strength(y)
    if lam <= 0.0 or t < 3:
        return y.copy()
    d = _second_difference_matrix(t)
    system = (sparse.identity(t) + lam * (d.T @ d)).tocsc()
    flat = y.reshape(t, -1)
    return splu(system).solve(flat).reshape(y.shape)


def continuous_quaternions(matrices: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations -> (T, 4) w-first unit quaternions, each with a non-negative
    dot product with its predecessor (no sign flips along the trajectory)."""
    q = matrix_to_quat_wxyz_np(matrices)
    flips = np.sign(np.einsum("ti,ti->t", q[1:], q[:-1]))
    flips[flips == 0] = 1.0
    q[1:] *= np.cumprod(flips)[:, None]
    return q


def smooth_rotations(matrices: np.ndarray, lam: float | None) -> np.ndarray:
    """Whittaker-smoothed rotation trajectory (see the module docstring).

    Parameters
    ----------
    matrices : (T, 3, 3) float
    lam : float or None
        As in :func:`smooth_series`; None picks it for the continuous quaternions.

    Returns
    -------
    (T, 3, 3) float64
        A copy of ``matrices`` where the strength is 0.
    """
    if len(matrices) < 3:
        return np.array(matrices, dtype=np.float64)
    q = continuous_quaternions(matrices)
    if lam is None:
        lam = gcv_strength(q)
    if lam <= 0.0:
        return np.array(matrices, dtype=np.float64)
    q = smooth_series(q, lam)
    return quat_wxyz_to_matrix_np(q / np.linalg.norm(q, axis=1, keepdims=True))


def _penalty_eigenvalues(t: int) -> np.ndarray:
    """Eigenvalues of ``D^T D`` for the (T-2, T) second-difference matrix D."""
    from scipy.linalg import eigvals_banded

    d = _second_difference_matrix(t)
    m = (d.T @ d).todia()
    bands = np.zeros((3, t))
    for k in range(3):  # upper form: bands[2 - k, j] = M[j - k, j]
        bands[2 - k, k:] = m.diagonal(k)
    return eigvals_banded(bands, lower=False)


def gcv_strength(values: np.ndarray, grid: np.ndarray | None = None) -> float:
    """The ``lam`` of the grid that minimises generalised cross-validation
    (Craven and Wahba 1979): ``T |y - H y|^2 / (T - tr H)^2`` with ``H`` the smoother.

    Parameters
    ----------
    values : (T, ...) float
    grid : (k,) float, optional
        Candidate strengths (default: 33 from 1e-2 to 1e6, log-spaced).

    Returns
    -------
    float
        0 (no smoothing) when the grid's smallest strength scores best, as it does for
        a trajectory without noise, or when the series is too short (T < 4).
    """
    y = np.asarray(values, dtype=np.float64)
    t = y.shape[0]
    if t < 4:
        return 0.0
    grid = np.logspace(-2, 6, 33) if grid is None else np.asarray(grid, dtype=np.float64)
    mu = _penalty_eigenvalues(t)
    flat = y.reshape(t, -1)
    best, best_score = 0.0, np.inf
    for lam in grid:
        resid = float(((flat - smooth_series(flat, lam)) ** 2).sum())
        dof = float((1.0 / (1.0 + lam * mu)).sum())
        score = t * resid / max(t - dof, 1e-12) ** 2
        if score < best_score:
            best, best_score = float(lam), score
    return 0.0 if best == float(grid[0]) else best
