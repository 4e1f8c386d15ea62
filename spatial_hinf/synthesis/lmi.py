"""Bounded-real-lemma LMI synthesis (Gahinet & Apkarian 1994 elimination form) in cvxpy.

The LMIs are posed in continuous time: discrete plants are mapped there by the exact
bilinear map (:func:`~spatial_hinf.synthesis._common.bilinear_d2c`), which preserves
stability and the H-infinity norm and is far better conditioned than the discrete
formulas for a 10 kHz model whose poles crowd near ``z = 1`` (DESIGN section 8).

Three cvxpy problems are solved:

1. elimination LMIs in ``R, S`` (Gahinet & Apkarian 1994, Thm. 4.3), minimising gamma::

       [N12 0; 0 I]^T [[A R + R A^T, R C1^T, B1], [C1 R, -g I, D11], [B1^T, D11^T, -g I]] [..] < 0
       [N21 0; 0 I]^T [[A^T S + S A, S B1, C1^T], [B1^T S, -g I, D11^T], [C1, D11, -g I]] [..] < 0
       [[R, I], [I, S]] >= 0,     N12 = ker [B2^T D12^T],   N21 = ker [C2 D21];

2. the same at the fixed level ``g1 = g*(1 + delta)`` maximising the margin, which gives
   a well-centred ``(R, S)`` (the optimum of 1 lies on the boundary);
3. the controller LMI: with the closed-loop Lyapunov matrix
   ``X = [[S, N], [N^T, I]]``, ``N N^T = S - R^{-1}`` (so that ``X^{-1}`` has leading
   block ``R``), the bounded real lemma is linear in the controller matrices
   ``Theta = [[AK, BK], [CK, DK]]``; minimise gamma over ``Theta``.

A singular plant (rank-deficient ``D12``/``D21``) needs no special treatment: only the
kernels change.

References
----------
P. Gahinet and P. Apkarian, "A linear matrix inequality approach to H-infinity control",
Int. J. Robust Nonlinear Control 4 (1994) 421-448.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from ..errors import InfeasibleError, InputError, SolverError
from ._common import Partition

__all__ = ["STATUS_MAP", "lmi_continuous", "LmiOutcome", "check_solver"]

#: cvxpy status -> (our status, usable). The one place where solver statuses are mapped;
#: ``optimal_inaccurate`` stays ``optimal_inaccurate`` (usable, but never reported optimal).
STATUS_MAP: dict[str, tuple[str, bool]] = {
    cp.OPTIMAL: ("optimal", True),
    cp.OPTIMAL_INACCURATE: ("optimal_inaccurate", True),
    cp.INFEASIBLE: ("infeasible", False),
    cp.INFEASIBLE_INACCURATE: ("infeasible_inaccurate", False),
    cp.UNBOUNDED: ("unbounded", False),
    cp.UNBOUNDED_INACCURATE: ("unbounded_inaccurate", False),
    "infeasible_or_unbounded": ("infeasible_or_unbounded", False),
    cp.USER_LIMIT: ("user_limit", False),
    cp.SOLVER_ERROR: ("solver_error", False),
}

_SDP_SOLVERS = ("CLARABEL", "SCS", "MOSEK", "CVXOPT", "COPT", "SDPA")


def check_solver(solver: Any) -> str:
    """Validate a cvxpy SDP solver name (case-insensitive) and return it upper-case."""
    if not isinstance(solver, str):
        raise InputError(f"solver: expected a cvxpy SDP solver name, found {solver!r}")
    name = solver.upper()
    installed = [s for s in cp.installed_solvers() if s in _SDP_SOLVERS]
    if name not in installed:
        raise InputError(
            f"solver: expected one of the installed cvxpy SDP solvers {installed}, found {solver!r}"
        )
    return name


@dataclass(frozen=True)
class LmiOutcome:
    """Result of the continuous-time LMI synthesis (controller in plant coordinates)."""

    ak: np.ndarray
    bk: np.ndarray
    ck: np.ndarray
    dk: np.ndarray
    gamma: float  # claimed bound of the controller LMI
    gamma_opt: float  # optimum of the elimination LMI (a lower bound up to solver accuracy)
    status: str
    iterations: int
    residual: float  # min eigenvalue margin of the controller BRL (>0 is strictly feasible)


def _null(m: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the kernel of ``m`` (SVD, relative tolerance)."""
    if m.shape[0] == 0:
        return np.eye(m.shape[1])
    u, s, vt = np.linalg.svd(m, full_matrices=True)
    tol = max(m.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0) * 1e3
    r = int(np.sum(s > tol))
    return vt[r:, :].T


def _sym(e: Any) -> Any:
    return 0.5 * (e + e.T)


def _solve(prob: cp.Problem, solver: str, stage: str) -> tuple[str, int]:
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise SolverError(
            f"{stage}: cvxpy solver {solver} failed ({exc}); try solver='SCS' or 'CLARABEL', "
            "or method='riccati'"
        ) from None
    status, ok = STATUS_MAP.get(prob.status, (str(prob.status), False))
    it = 0
    stats = getattr(prob, "solver_stats", None)
    if stats is not None and stats.num_iters is not None:
        it = int(stats.num_iters)
    if not ok:
        if status.startswith("infeasible"):
            raise InfeasibleError(
                f"{stage}: the LMI is {status} with {solver}; the plant may not be "
                "stabilisable from u or detectable from y (see check_assumptions())"
            )
        raise SolverError(
            f"{stage}: {solver} returned status {status!r}; try another solver "
            "(solver='SCS'/'CLARABEL') or method='riccati'"
        )
    return status, it


def _elimination(
    pt: Partition,
    solver: str,
    gamma_fixed: float | None,
    eps: float,
    discrete: bool = False,
    bound: float = 1e4,
) -> tuple[np.ndarray, np.ndarray, float, str, int]:
    a, b1, b2, c1, c2 = pt.A, pt.B1, pt.B2, pt.C1, pt.C2
    d11, d12, d21 = pt.D11, pt.D12, pt.D21
    n = pt.n
    m1, m2, p1, p2 = pt.dims
    n12 = _null(np.hstack([b2.T, d12.T]))  # (n+p1) x k1
    n21 = _null(np.hstack([c2, d21]))  # (n+m1) x k2
    r = cp.Variable((n, n), symmetric=True)
    s = cp.Variable((n, n), symmetric=True)
    cons = []
    if gamma_fixed is None:
        g = cp.Variable(nonneg=True)
        t = None
    else:
        g = gamma_fixed
        t = cp.Variable()
    marg = eps if t is None else t
    w1 = sla.block_diag(n12, np.eye(m1))
    if discrete:
        mr = cp.bmat(
            [
                [a @ r @ a.T - r, a @ r @ c1.T, b1],
                [c1 @ r @ a.T, c1 @ r @ c1.T - g * np.eye(p1), d11],
                [b1.T, d11.T, -g * np.eye(m1)],
            ]
        )
    else:
        mr = cp.bmat(
            [
                [a @ r + r @ a.T, r @ c1.T, b1],
                [c1 @ r, -g * np.eye(p1), d11],
                [b1.T, d11.T, -g * np.eye(m1)],
            ]
        )
    w2 = sla.block_diag(n21, np.eye(p1))
    if discrete:
        ms = cp.bmat(
            [
                [a.T @ s @ a - s, a.T @ s @ b1, c1.T],
                [b1.T @ s @ a, b1.T @ s @ b1 - g * np.eye(m1), d11.T],
                [c1, d11, -g * np.eye(p1)],
            ]
        )
    else:
        ms = cp.bmat(
            [
                [a.T @ s + s @ a, s @ b1, c1.T],
                [b1.T @ s, -g * np.eye(m1), d11.T],
                [c1, d11, -g * np.eye(p1)],
            ]
        )
    if w1.shape[1]:
        cons.append(_sym(w1.T @ mr @ w1) << -marg * np.eye(w1.shape[1]))
    if w2.shape[1]:
        cons.append(_sym(w2.T @ ms @ w2) << -marg * np.eye(w2.shape[1]))
    cons.append(cp.bmat([[r, np.eye(n)], [np.eye(n), s]]) >> marg * np.eye(2 * n))
    if t is None:
        obj = cp.Minimize(g)
    else:
        # centring: bounded R, S (the optimum of step 1 may lie at infinity when the
        # Riccati solutions are singular), maximal margin
        cons += [r << bound * np.eye(n), s << bound * np.eye(n), t <= 1.0]
        obj = cp.Maximize(t)
    prob = cp.Problem(obj, cons)
    status, it = _solve(prob, solver, "elimination LMI" if t is None else "centring LMI")
    gval = float(g.value) if t is None else float(gamma_fixed)
    return np.array(r.value), np.array(s.value), gval, status, it


def _controller_lmi(
    pt: Partition,
    r: np.ndarray,
    s: np.ndarray,
    solver: str,
    eps: float,
    discrete: bool = False,
    theta_weight: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float, str, int]:
    a, b1, b2, c1, c2 = pt.A, pt.B1, pt.B2, pt.C1, pt.C2
    d11, d12, d21 = pt.D11, pt.D12, pt.D21
    n = pt.n
    m1, m2, p1, p2 = pt.dims
    k = n
    rinv = np.linalg.inv(0.5 * (r + r.T))
    ev, v = np.linalg.eigh(0.5 * (s + s.T) - 0.5 * (rinv + rinv.T))
    nmat = v * np.sqrt(np.clip(ev, 0.0, None))
    x = np.block([[s, nmat], [nmat.T, np.eye(k)]])
    x = 0.5 * (x + x.T)
    a0 = sla.block_diag(a, np.zeros((k, k)))
    bb = np.block([[np.zeros((n, k)), b2], [np.eye(k), np.zeros((k, m2))]])
    cc = np.block([[np.zeros((k, n)), np.eye(k)], [c2, np.zeros((p2, k))]])
    b0w = np.vstack([b1, np.zeros((k, m1))])
    d0w = np.vstack([np.zeros((k, m1)), d21])
    c0z = np.hstack([c1, np.zeros((p1, k))])
    d0u = np.hstack([np.zeros((p1, k)), d12])
    # congruence with X = L L^T: closed-loop coordinates L^T x make the Lyapunov matrix the
    # identity, which conditions the controller LMI far better (X itself may span 1e6)
    evx, vx = np.linalg.eigh(x)
    if evx[0] <= 1e-12 * evx[-1]:
        raise SolverError("controller LMI: closed-loop Lyapunov matrix from (R, S) is not "
                          "positive definite (R inaccurate); try another solver")
    lchol = vx * np.sqrt(evx)  # X = L L^T
    lt = lchol.T
    lti = vx / np.sqrt(evx)  # L^{-T}
    a0 = lt @ a0 @ lti
    bb = lt @ bb
    cc = cc @ lti
    b0w = lt @ b0w
    c0z = c0z @ lti
    x = np.eye(x.shape[0])
    th = cp.Variable((k + m2, k + p2))
    # a tiny penalty theta_weight ||Theta||_F selects a moderate realisation and keeps the
    # conic problem bounded (measured: without it Clarabel fails on near-degenerate X)
    g = cp.Variable(nonneg=True)
    if discrete:
        # [[X^-1, Acl, Bcl, 0], [Acl^T, X, 0, Ccl^T], [Bcl^T, 0, g I, Dcl^T],
        #  [0, Ccl, Dcl, g I]] > 0
        xi = np.linalg.inv(x)
        xi = 0.5 * (xi + xi.T)
        nn = 2 * n

        def brl(thx, gx, lib):
            acl = a0 + bb @ thx @ cc
            bcl = b0w + bb @ thx @ d0w
            ccl = c0z + d0u @ thx @ cc
            dcl = d11 + d0u @ thx @ d0w
            z = lib.zeros
            return lib.bmat(
                [
                    [xi, acl, bcl, z((nn, p1))],
                    [acl.T, x, z((nn, m1)), ccl.T],
                    [bcl.T, z((m1, nn)), gx * np.eye(m1), dcl.T],
                    [z((p1, nn)), ccl, dcl, gx * np.eye(p1)],
                ]
            )

        class _Np:
            zeros = staticmethod(np.zeros)
            bmat = staticmethod(np.block)

        class _Cp:
            zeros = staticmethod(np.zeros)
            bmat = staticmethod(cp.bmat)

        prob = cp.Problem(cp.Minimize(g + theta_weight * cp.norm(th, "fro")),
                          [_sym(brl(th, g, _Cp)) >> 0])
        status, it = _solve(prob, solver, "controller LMI")
        thv = np.array(th.value)
        gv = float(g.value)
        mval = brl(thv, gv, _Np)
        resid = float(np.min(np.linalg.eigvalsh(0.5 * (mval + mval.T))))
    else:
        xacl = x @ a0 + (x @ bb) @ th @ cc
        xbcl = x @ b0w + (x @ bb) @ th @ d0w
        ccl = c0z + d0u @ th @ cc
        dcl = d11 + d0u @ th @ d0w
        big = cp.bmat(
            [
                [xacl + xacl.T, xbcl, ccl.T],
                [xbcl.T, -g * np.eye(m1), dcl.T],
                [ccl, dcl, -g * np.eye(p1)],
            ]
        )
        prob = cp.Problem(cp.Minimize(g + theta_weight * cp.norm(th, "fro")),
                          [_sym(big) << 0])
        status, it = _solve(prob, solver, "controller LMI")
        thv = np.array(th.value)
        gv = float(g.value)
        # residual: margin of the BRL at the returned point (recomputed in numpy)
        xa = x @ a0 + x @ bb @ thv @ cc
        xb = x @ b0w + x @ bb @ thv @ d0w
        cv = c0z + d0u @ thv @ cc
        dv = d11 + d0u @ thv @ d0w
        mval = np.block(
            [[xa + xa.T, xb, cv.T], [xb.T, -gv * np.eye(m1), dv.T], [cv, dv, -gv * np.eye(p1)]]
        )
        resid = float(-np.max(np.linalg.eigvalsh(0.5 * (mval + mval.T))))
    ak, bk = thv[:k, :k], thv[:k, k:]
    ck, dk = thv[k:, :k], thv[k:, k:]
    return ak, bk, ck, dk, gv, resid, status, it


def lmi_continuous(
    pt: Partition,
    *,
    solver: str = "CLARABEL",
    gamma_tol: float = 1e-4,
    eps: float = 1e-9,
    discrete: bool = False,
) -> LmiOutcome:
    """Elimination-form H-infinity LMI synthesis for a (well scaled) continuous plant.

    Parameters
    ----------
    pt : Partition
        Continuous-time plant with ``D22 = 0``; should be scaled so that the optimal
        gamma is of order one and the closed-loop Gramian is well conditioned.
    solver : str
        cvxpy SDP solver.
    gamma_tol : float
        Relative back-off ``delta = gamma_tol / 2`` of the centring step.
    eps : float
        Strictness margin of the elimination LMIs (measured: 0 instead of 1e-9 moved the
        SB10DD result from 111.35 to 111.53 and did not rescue the 1e6-weight plant).
    discrete : bool
        Use the discrete-time bounded real lemma (DESIGN section 8 formulas) instead of
        the continuous one; ``pt`` is then a discrete plant.

    Returns
    -------
    LmiOutcome

    Raises
    ------
    SolverError, InfeasibleError
        Mapped from the cvxpy status through :data:`STATUS_MAP`.
    """
    # u and y scaling (the kernels are invariant; the controller matrices become O(1))
    su = 1.0 / np.maximum(np.linalg.norm(np.vstack([pt.B2, pt.D12]), axis=0), 1e-300)
    sy = 1.0 / np.maximum(np.linalg.norm(np.hstack([pt.C2, pt.D21]), axis=1), 1e-300)
    pt0 = pt
    pt = pt.replace(B2=pt.B2 * su, D12=pt.D12 * su, C2=sy[:, None] * pt.C2,
                    D21=sy[:, None] * pt.D21)
    try:
        r, s, gopt, st1, it1 = _elimination(pt, solver, None, eps, discrete)
    except SolverError:
        # measured: on the 1e6-weight plant the u/y-scaled kernels made Clarabel fail while
        # the unscaled ones did not (the kernels are the same subspaces)
        r, s, gopt, st1, it1 = _elimination(pt0, solver, None, eps, discrete)
    last: Exception | None = None
    it2 = 0
    st2 = st1
    best = None
    rs_bound = 1e4  # measured: larger bounds make Clarabel fail in the centring step
    good = gopt * (1.0 + max(gamma_tol, 1e-6))
    # first directly from the optimal (R, S), then from centred (R, S) at increasing
    # back-offs (bounded); keep the best controller bound
    deltas = sorted({0.0, 0.5 * gamma_tol, 1e-4, 1e-3, 3e-3, 1e-2})
    for delta in deltas:
        try:
            if delta == 0.0:
                r2, s2 = r, s
            else:
                r2, s2, _, st2, i2 = _elimination(pt, solver, gopt * (1.0 + delta), eps,
                                                  discrete, bound=rs_bound)
                it2 += i2
            out = None
            for tw in (1e-10, 1e-6, 1e-3):
                try:
                    out = _controller_lmi(pt, r2, s2, solver, eps, discrete, theta_weight=tw)
                    break
                except SolverError as exc:
                    last = exc
            if out is None:
                continue
        except (SolverError, InfeasibleError) as exc:
            last = exc
            continue
        it2 += out[7]
        if best is None or out[4] < best[4]:
            best = out
        if best[4] <= good:
            break
    if best is None:
        raise SolverError(
            f"controller reconstruction failed at back-offs up to 1e-2 ({last}); try "
            "solver='SCS', method='riccati' or a larger gamma_tol"
        )
    ak, bk, ck, dk, gk, resid, st3, it3 = best
    bk = bk * sy[None, :]
    ck = su[:, None] * ck
    dk = su[:, None] * dk * sy[None, :]
    statuses = [st1, st2, st3]
    status = "optimal" if all(x == "optimal" for x in statuses) else "optimal_inaccurate"
    return LmiOutcome(ak, bk, ck, dk, gk, gopt, status, it1 + it2 + it3, resid)
