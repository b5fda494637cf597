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
Brand 1981, squared activations) solved as a bounded least-squares problem, so an unreachable
torque degrades into the closest reachable one instead of failing; the residual says how close.

The solver is DAQP (Arnström, Bemporad & Axehill 2022, "A dual active-set solver for embedded
quadratic programming using recursive LDLᵀ updates", IEEE TAC; the ``daqp`` package), on the
normal equations of the least-squares problem: a dense strictly convex QP with simple bounds,
the size (50-150 unknowns) such solvers are built for. Warm start (``start=``): a controller that
solves the same problem every 2 ms step can start from the previous step's solution, whose active
set (the activations at a bound) rarely changes from one step to the next; DAQP then begins from
its multipliers (``Solution.dual``) and needs fewer iterations (the neck's problems along a
head turn: 0.54 ms a solve warm, 0.68 ms from scratch). Where DAQP does not
report an optimum (a singular normal matrix: degenerate constraint rows) the problem goes to
SciPy's BVLS (Stark & Parker 1995) from scratch, and on the rare step where that returns NaN to
SciPy's trust-region solver. The problem is strictly convex in the activations, so all give the
same activations (tested against BVLS to 1e-9; ``benchmarks/bench_solvers.py`` times DAQP warm
against BVLS from scratch on the neck's problems along a head turn).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from ..errors import BiolabError

#: Default effort weight w (per squared activation, relative to a squared N·m of residual).
EFFORT_WEIGHT = 1e-4
#: DAQP's feasibility tolerances: the defaults (1e-6) left activations 1e-8 from BVLS's optimum
#: on the neck's problems, these about 1e-9 at the same cost; bounds beyond DAQP_INF are none.
PRIMAL_TOL, DUAL_TOL = 1e-10, 1e-12
DAQP_INF = 1e30
SOLVERS = ("daqp", "bvls")


@dataclass(frozen=True)
class Solution:
    """Result of :func:`solve_activations`.

    Attributes
    ----------
    activation : numpy.ndarray
        Per-muscle activations, within their bounds.
    constraint_force : numpy.ndarray
        Constraint forces λ: one per equality row, then one (≥ 0) per active joint limit.
    torque : numpy.ndarray or None
        The requested generalized forces τ (None for activations that no demand was computed
        for: a voluntary DNN's, :class:`~biolab.control.HeadController`).
    residual : numpy.ndarray or None
        ``Aᵀ a + Jᵀ λ − τ`` per degree of freedom (N·m or N); None with ``torque``.
    dual : numpy.ndarray or None
        Per unknown (activations, then constraint forces), DAQP's multiplier of its bound in
        the scaled problem of ``_daqp`` (0: free): the active set a warm start begins from; None
        when a fallback solved it.
    """

    activation: np.ndarray
    constraint_force: np.ndarray
    torque: np.ndarray
    residual: np.ndarray
    dual: np.ndarray | None = None

    @property
    def relative_residual(self) -> float:
        """``‖residual‖ / ‖τ‖``, the fraction of the requested torque not produced."""
        return float(np.linalg.norm(self.residual) / max(np.linalg.norm(self.torque), 1e-12))


def solve_activations(A: np.ndarray, tau: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      J: np.ndarray | None = None, effort_weight: float = EFFORT_WEIGHT,
                      torque_scale: float = 1.0, J_limit: np.ndarray | None = None,
                      residual_weight: np.ndarray | None = None,
                      rest_activation: float | np.ndarray = 0.0, start: "Solution | None" = None,
                      solver: str = "daqp") -> Solution:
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
    solver
        ``"daqp"`` (the default: DAQP, falling back to BVLS) or ``"bvls"`` (SciPy's BVLS from
        scratch alone: the reference the tests and ``benchmarks/bench_solvers.py`` compare with).
    """
    if solver not in SOLVERS:
        raise BiolabError(f"solver {solver!r} is not one of {SOLVERS}; give one of them")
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
    dual = None
    if start is not None and start.dual is not None and start.activation.size == m:
        # When the constraint rows changed (a joint limit reached or left) the muscles' part of
        # the active set still holds; the new rows start inactive.
        dual = start.dual if start.dual.size == lo.size else np.concatenate([start.dual[:m], np.zeros(lo.size - m)])
    x, dual = _daqp(design, rhs, lo, hi, dual) if solver == "daqp" else (None, None)
    if x is None:
        x = lsq_linear(design, rhs, bounds=(lo, hi), method="bvls", lsq_solver="exact").x
    if not np.isfinite(x).all():
        # SciPy's BVLS returned NaN on a degenerate step (a reaching arm in the cannon loop,
        # once in 10 shots); the trust-region solver of the same problem does not.
        x = lsq_linear(design, rhs, bounds=(lo, hi), method="trf", lsq_solver="exact").x
    a, lam = x[:m], x[m:]
    residual = A.T @ a + J.T @ lam - np.asarray(tau, dtype=float)
    return Solution(a, lam, np.asarray(tau, dtype=float), residual, dual)


def _daqp(D: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
          dual: np.ndarray | None) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``argmin ‖D x − b‖`` within ``[lo, hi]`` by DAQP, warm from the multipliers ``dual``.

    The unknowns are scaled to a unit diagonal of the normal matrix first (x = s y): the
    activations' and the constraint forces' columns differ by orders of magnitude, and unscaled
    (condition number ~1e14 on the arm) DAQP took 300-2,300 iterations to activations up to 0.6
    from the optimum (one of 12 arm problems unfinished in 10,000); scaled, 13-62 iterations to
    1e-6 on all 12 (against BVLS).
    Returns the solution (clipped into the box: DAQP meets the bounds to its primal tolerance)
    and the scaled problem's multipliers of the bounds, or ``(None, None)`` where DAQP reports
    no optimum.
    """
    import daqp

    G, f = D.T @ D, -(D.T @ b)
    diag = np.diag(G)
    if not np.all(diag > 0):        # an unknown that does not enter the problem: singular
        return None, None
    s = 1.0 / np.sqrt(diag)
    kw = {} if dual is None else {"dual_start": dual}
    y, _, flag, info = daqp.solve(G * s[:, None] * s[None, :], f * s, np.zeros((0, len(f))),
                                  np.minimum(hi / s, DAQP_INF), np.maximum(lo / s, -DAQP_INF),
                                  primal_tol=PRIMAL_TOL, dual_tol=DUAL_TOL, **kw)
    if flag != 1 or not np.isfinite(y).all():
        return None, None
    return np.clip(y * s, lo, hi), np.asarray(info["lam"], dtype=float)
