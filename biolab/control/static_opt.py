"""Bounded static optimisation: the least effort that makes the muscles produce a joint torque.

Given the generalized forces the muscles must produce on a set of degrees of freedom,

    τ = Aᵀ a + Jᵀ λ,     A[i, :] = moment_i · gain_i  (so muscle i contributes A[i] a_i),

solve for activations ``a`` within per-muscle bounds (the activation dynamics' reach in one step,
see :mod:`biolab.control.muscles`) and free equality-constraint forces ``λ`` (myo_sim couples
joints such as the scapula to the humerus by equality constraints; their forces are unknowns of
the balance, not errors; so are the one-sided forces of joint limits the complex presses
against), minimising

    ‖(Aᵀ a + Jᵀ λ − τ) / s‖² + w ‖a − a_rest‖²

with ``s`` a torque scale (1 N·m), ``w`` the effort weight and ``a_rest`` 0 (least effort) or a
co-contraction floor. A small ``w`` makes this the
classic "minimise effort subject to moment arms × muscle forces = joint torques" (Crowninshield &
Brand 1981, squared activations) solved as a bounded least-squares problem (SciPy's
``lsq_linear``, bounded-variable least squares), so an unreachable torque degrades into the
closest reachable one instead of failing; the residual says how close.

Warm start (``start=``): a controller that solves the same problem every 2 ms step can start from
the previous step's solution, whose active set (the activations at a bound) rarely changes from
one step to the next. :func:`solve_activations` then runs the active-set iteration of
Stark & Parker (1995, BVLS; Lawson & Hanson's NNLS for two-sided bounds) from that point instead
of from the unconstrained solution, each subproblem a Cholesky solve of the normal equations'
free block; if it has not converged in :data:`WARM_ITERATIONS` iterations it falls back to
SciPy's BVLS from scratch. The problem is strictly convex in the activations, so both give the
same activations (tested against BVLS; `benchmarks/bench_solvers.py`: 4× faster on the neck's
problems along a head turn, equal within 4e-10).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

#: Default effort weight w (per squared activation, relative to a squared N·m of residual).
EFFORT_WEIGHT = 1e-4
#: Warm-started active-set iterations before falling back to BVLS from scratch, and the KKT
#: tolerance (gradient of the scaled objective) at which an iteration stops.
WARM_ITERATIONS = 100
KKT_TOL = 1e-10


@dataclass(frozen=True)
class Solution:
    """Result of :func:`solve_activations`.

    Attributes
    ----------
    activation : numpy.ndarray
        Per-muscle activations, within their bounds.
    constraint_force : numpy.ndarray
        Constraint forces λ: one per equality row, then one (≥ 0) per active joint limit.
    torque : numpy.ndarray
        The requested generalized forces τ.
    residual : numpy.ndarray
        ``Aᵀ a + Jᵀ λ − τ`` per degree of freedom (N·m or N).
    bound : numpy.ndarray
        Per unknown (activations, then constraint forces): −1 at its lower bound, +1 at its
        upper bound, 0 free; the active set a warm start begins from.
    """

    activation: np.ndarray
    constraint_force: np.ndarray
    torque: np.ndarray
    residual: np.ndarray
    bound: np.ndarray | None = None

    @property
    def relative_residual(self) -> float:
        """``‖residual‖ / ‖τ‖``, the fraction of the requested torque not produced."""
        return float(np.linalg.norm(self.residual) / max(np.linalg.norm(self.torque), 1e-12))


def solve_activations(A: np.ndarray, tau: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      J: np.ndarray | None = None, effort_weight: float = EFFORT_WEIGHT,
                      torque_scale: float = 1.0, J_limit: np.ndarray | None = None,
                      residual_weight: np.ndarray | None = None,
                      rest_activation: float | np.ndarray = 0.0, start: "Solution | None" = None) -> Solution:
    """Least-effort activations producing ``tau``; see the module docstring.

    Parameters
    ----------
    A
        ``(m, d)``: generalized force per unit activation of each of m muscles on d DOFs.
    tau
        ``(d,)`` generalized forces the muscles (with the constraints) must produce.
    lower, upper
        ``(m,)`` activation bounds.
    J
        ``(c, d)`` equality-constraint Jacobian restricted to the DOFs, or ``None``.
    effort_weight, torque_scale
        ``w`` and ``s`` of the objective.
    J_limit
        ``(l, d)`` Jacobian of active joint limits (one-sided: their forces are ≥ 0), or ``None``.
    residual_weight
        ``(d, d)`` matrix ``W`` of the residual term ``‖W r / s‖²``; default the identity.
    rest_activation
        The effort term is ``w ‖a − rest‖²``: 0 for least effort, a floor for co-contraction
        (a stiffer, stabler posture at the same net torque).
    start
        A previous :class:`Solution` of a problem of the same shape (the last control step's):
        warm start, see the module docstring. Ignored when the shapes differ.
    """
    A = np.asarray(A, dtype=float)
    m, d = A.shape
    J = np.zeros((0, d)) if J is None else np.asarray(J, dtype=float)
    J_limit = np.zeros((0, d)) if J_limit is None else np.asarray(J_limit, dtype=float)
    c = J.shape[0]
    J = np.vstack([J, J_limit])
    sw = np.sqrt(effort_weight)
    # Unknowns [a, λ]: torque rows scaled by 1/s, then √w·a rows for the effort.
    W = np.eye(d) if residual_weight is None else np.asarray(residual_weight, dtype=float)
    design = np.block([[W @ A.T / torque_scale, W @ J.T / torque_scale],
                       [sw * np.eye(m), np.zeros((m, J.shape[0]))]])
    rhs = np.concatenate([W @ np.asarray(tau, dtype=float) / torque_scale,
                          sw * np.broadcast_to(np.asarray(rest_activation, dtype=float), (m,))])
    lo = np.concatenate([lower, np.full(c, -np.inf), np.zeros(J_limit.shape[0])])
    hi = np.concatenate([np.maximum(upper, lower), np.full(J.shape[0], np.inf)])
    x = None
    if start is not None and start.bound is not None and start.activation.size == m:
        # The previous active set on this step's bounds: a muscle that was ramping at its
        # activation-dynamics limit most likely still is. When the constraint rows changed (a
        # joint limit reached or left), the activations still start there, the forces at zero.
        same = start.bound.size == lo.size
        previous = np.concatenate([start.activation, start.constraint_force if same else np.zeros(lo.size - m)])
        bound = start.bound if same else np.concatenate([start.bound[:m], np.zeros(lo.size - m, np.int8)])
        x = _warm_bvls(design, rhs, lo, hi, np.where(bound < 0, lo, np.where(bound > 0, hi, previous)))
    if x is None:
        x = lsq_linear(design, rhs, bounds=(lo, hi), method="bvls", lsq_solver="exact").x
    if not np.isfinite(x).all():
        # SciPy's BVLS returned NaN on a degenerate step (a reaching arm in the cannon loop,
        # once in 10 shots); the trust-region solver of the same problem does not.
        x = lsq_linear(design, rhs, bounds=(lo, hi), method="trf", lsq_solver="exact").x
    a, lam = x[:m], x[m:]
    residual = A.T @ a + J.T @ lam - np.asarray(tau, dtype=float)
    bound = np.where(x <= lo, -1, np.where(x >= hi, 1, 0)).astype(np.int8)
    return Solution(a, lam, np.asarray(tau, dtype=float), residual, bound)


def _warm_bvls(D: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, x0: np.ndarray,
               iterations: int | None = None) -> np.ndarray | None:
    """``argmin ‖D x − b‖`` within ``[lo, hi]`` by the active-set iteration from ``x0``.

    Each iteration solves the least-squares problem on the free variables and moves towards its
    solution as far as the bounds allow (fixing the variables that hit one, which lowers the
    objective monotonically), then frees the bound variable whose gradient points furthest into
    the box.
    Returns None when the KKT conditions are not met after ``iterations`` (default
    :data:`WARM_ITERATIONS`; the caller falls back).
    """
    from scipy.linalg.lapack import dposv

    x = np.clip(x0, lo, hi)
    at_lo, at_hi = x <= lo, x >= hi
    # The normal equations once: each subproblem is then a Cholesky solve of its free block,
    # 5-10x cheaper than an SVD least squares of the tall D (the effort rows keep the activation
    # block positive definite; a singular block, degenerate constraint rows, takes the SVD path).
    G, h = D.T @ D, D.T @ b
    tol = KKT_TOL * max(1.0, float(np.abs(h).max()))
    for _ in range(WARM_ITERATIONS if iterations is None else iterations):
        free = ~(at_lo | at_hi)
        while free.any():
            fixed = ~free
            rows = G[free]
            # LAPACK's Cholesky solve straight: SciPy's wrappers cost more than the 100×100 solve
            _, z, info = dposv(rows[:, free], h[free] - rows[:, fixed] @ x[fixed], overwrite_a=True, overwrite_b=True)
            if info:
                z = np.linalg.lstsq(D[:, free], b - D[:, fixed] @ x[fixed], rcond=None)[0]
            xf, lf, hf = x[free], lo[free], hi[free]
            out = (z < lf) | (z > hf)
            if not out.any():
                x[free] = z
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(out, np.where(z < lf, (lf - xf) / (z - xf), (hf - xf) / (z - xf)), np.inf)
            block = int(np.argmin(room))
            x[free] = np.clip(xf + float(np.clip(room[block], 0.0, 1.0)) * (z - xf), lf, hf)
            # the variable that stops the step lands on its bound exactly: rounding could leave it
            # a hair inside, and the same step would then repeat, shorter each time, for ever
            i = np.flatnonzero(free)[block]
            x[i] = lo[i] if z[block] < lf[block] else hi[i]
            at_lo |= free & (x <= lo)
            at_hi |= free & (x >= hi)
            free = ~(at_lo | at_hi)
        g = G @ x - h
        violation = np.where(at_lo, -g, 0.0) + np.where(at_hi, g, 0.0)
        worst = int(np.argmax(violation))
        if violation[worst] <= tol:
            return x
        # One variable at a time (Lawson & Hanson): the subproblem then moves it into the box,
        # so the iteration cannot cycle.
        at_lo[worst] = at_hi[worst] = False
    return None
