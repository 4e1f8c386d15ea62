"""Bounded-real-lemma LMI synthesis in cvxpy (Gahinet & Apkarian 1994; Scherer et al. 1997).

General plants are posed in continuous time: discrete plants are mapped there by the
exact bilinear map (:func:`~spatial_hinf.lti.bilinear_d2c`), which preserves
stability and the H-infinity norm and is far better conditioned than the discrete
formulas for a 10 kHz model whose poles crowd near ``z = 1`` (docs "How hinfsyn works").

General (output-feedback) plants, :func:`lmi_continuous`:

1. elimination LMIs in ``R, S`` (Gahinet & Apkarian 1994, Thm. 4.3), minimising gamma::

       [N12 0; 0 I]^T [[A R + R A^T, R C1^T, B1], [C1 R, -g I, D11], [B1^T, D11^T, -g I]] [..] < 0
       [N21 0; 0 I]^T [[A^T S + S A, S B1, C1^T], [B1^T S, -g I, D11^T], [C1, D11, -g I]] [..] < 0
       [[R, I], [I, S]] >= 0,     N12 = ker [B2^T D12^T],   N21 = ker [C2 D21];

   re-solved (at most ``max_rebalance`` times) in the state coordinates where the
   previous ``(R, S)`` are equal and diagonal, while that lowers gamma and the spread,
   then (at most as often again) while it lowers gamma alone;
2. the controller at ``g1 = g (1 + delta)``: the centred change-of-variables LMI
   (Scherer, Gahinet & Chilali 1997) with the controller by explicit formulas, at the
   smallest ``delta`` (from ``gamma_tol / 2``, growing geometrically) whose controller
   verifies, then towards ``g`` by a homotopy in coordinates that follow the growth of
   ``(X, Y)``, each step's growth bounded by its back-off's ratio; if that misses
   ``gamma_tol``, also the controller LMI on the closed-loop Lyapunov matrix built from
   centred ``(R, S)``; where a verified norm undercuts the SDP optimum (which it can for
   unbounded ``(R, S)``), levels below that norm. The best controller whose closed loop
   verifiably achieves its level is returned.

Disturbance-feedforward plants (``D21`` invertible, ``A - B1 D21^{-1} C2`` stable; the
preview feedforward plant of paper eq. (9) with ``y = w``): the output-feedback optimum
is the full-information one, so one Lyapunov matrix suffices (:func:`_lmi_df`,
continuous; :func:`lmi_df_discrete`, discrete, posed in discrete time because the
bilinear image of such a plant can have ``D12 = P12(-1) ~ 0``).

A singular plant (rank-deficient ``D12``/``D21``) needs no special treatment: only the
kernels change.

The elimination and change-of-variables LMIs are posed with the plant's data as cvxpy
parameters, affine in them times the unknowns (cvxpy's DPP rules; products of two data
matrices with one unknown enter through Kronecker factors, ``vec(P X Q) = (Q^T kron P)
vec(X)``). Each shape is compiled once per thread (:func:`_per_shape`); the levels,
coordinates and plants that follow only substitute values. The data keep the zero blocks
of the textbook forms, whose sparsity the solver's chordal decomposition uses.

References
----------
P. Gahinet and P. Apkarian, "A linear matrix inequality approach to H-infinity control",
Int. J. Robust Nonlinear Control 4 (1994) 421-448.
C. Scherer, P. Gahinet and M. Chilali, "Multiobjective output-feedback control via LMI
optimization", IEEE Trans. Automat. Control 42 (1997) 896-911.
K. Zhou, J. C. Doyle and K. Glover, Robust and Optimal Control, Prentice Hall 1996,
Sec. 16.7 (disturbance feedforward).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from ..errors import InfeasibleError, InputError, SolverError
from ..lti import Partition, make_ss, similarity, spectral_bound
from .certificate import disturbance_feedforward
from .norms import hinf_norm
from .reductions import balanced_pair

__all__ = ["STATUS_MAP", "lmi_continuous", "lmi_df_discrete", "LmiOutcome", "check_solver",
           "sdp_deadline"]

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
    norm: float  # closed-loop norm of this controller on the plant it was designed for
    #: the other controllers the synthesis verified, ``((ak, bk, ck, dk), norm)`` by
    #: increasing norm (:func:`_verified`)
    others: tuple = ()


def _null(m: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the kernel of ``m`` (SVD, relative tolerance)."""
    if m.shape[0] == 0:
        return np.eye(m.shape[1])
    u, s, vt = np.linalg.svd(m, full_matrices=True)
    tol = max(m.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0) * 1e3
    r = int(np.sum(s > tol))
    return vt[r:, :].T


def _spread(r: np.ndarray, s: np.ndarray) -> float:
    """Eigenvalue spread of the pair ``(R, S)``: the conditioning the solver sees."""
    ev = np.concatenate([np.linalg.eigvalsh(0.5 * (r + r.T)), np.linalg.eigvalsh(0.5 * (s + s.T))])
    if ev.size == 0:
        return 1.0
    if np.min(ev) <= 0:
        return np.inf
    return float(np.max(ev) / np.min(ev))


def _closed_norm(pt: Partition, ak, bk, ck, dk) -> float:
    """H-infinity norm of ``F_l(pt, K)`` (``D22 = 0``); ``inf`` if unstable."""
    acl = np.block([[pt.A + pt.B2 @ dk @ pt.C2, pt.B2 @ ck], [bk @ pt.C2, ak]])
    disc = pt.discrete
    if not np.all(np.isfinite(acl)) or spectral_bound(acl, disc) >= (1.0 if disc else 0.0):
        return float("inf")
    bcl = np.vstack([pt.B1 + pt.B2 @ dk @ pt.D21, bk @ pt.D21])
    ccl = np.hstack([pt.C1 + pt.D12 @ dk @ pt.C2, pt.D12 @ ck])
    dcl = pt.D11 + pt.D12 @ dk @ pt.D21
    return float(hinf_norm(make_ss(acl, bcl, ccl, dcl, pt.dt if disc else 0)))


#: Within :func:`lmi_continuous`, the list every verified controller is added to.
_VERIFIED: contextvars.ContextVar[list | None] = contextvars.ContextVar("verified",
                                                                        default=None)


def _verified(pt: Partition, out: tuple, level: float) -> float | None:
    """Closed-loop norm of a reconstructed controller ``out[:4]`` if it achieves ``level``
    (recorded in :data:`_VERIFIED`)."""
    nrm = _closed_norm(pt, *out[:4])
    if not nrm <= level * (1.0 + 1e-6):
        return None
    seen = _VERIFIED.get()
    if seen is not None:
        seen.append((*out[:4], nrm))
    return nrm


def _sym(e: Any) -> Any:
    return 0.5 * (e + e.T)


#: Clarabel settings tried first (then Clarabel's defaults). The static regularisation of
#: the KKT system bounds the attainable accuracy of the optimum relative to the spread of
#: (R, S): at Clarabel's default (1e-8) an inherent spread of 1e4 leaves the optimum about
#: 1e-5 high; 1e-11 keeps it near 1e-6 while the factorisation stays stable.
CLARABEL_SETTINGS: dict[str, float] = {"static_regularization_constant": 1e-11}


#: ``time.perf_counter()`` value after which no SDP is started, and at which Clarabel
#: stops a running one (its ``time_limit``); set per :func:`hinfsyn` call by
#: :func:`sdp_deadline`, so that a strategy with many SDPs still keeps the time budget.
_DEADLINE: contextvars.ContextVar[float] = contextvars.ContextVar("sdp_deadline",
                                                                  default=float("inf"))


@contextlib.contextmanager
def sdp_deadline(t: float) -> Iterator[None]:
    """Within the block, SDPs end at ``time.perf_counter() == t`` (:data:`_DEADLINE`)."""
    token = _DEADLINE.set(min(t, _DEADLINE.get()))
    try:
        yield
    finally:
        _DEADLINE.reset(token)


def _solve(prob: cp.Problem, solver: str, stage: str) -> tuple[str, int]:
    """Solve with the settings of :data:`CLARABEL_SETTINGS`, then the defaults.

    The next settings are tried until one answer is ``optimal``. If a later attempt
    raises or gives an unusable status after a usable (``optimal_inaccurate``) one, the
    usable one's variable values are restored (rather than solved for again). Past the
    deadline of :func:`sdp_deadline` no attempt starts (``SolverError``, or the usable
    answer).
    """
    attempts = [CLARABEL_SETTINGS, {}] if solver == "CLARABEL" else [{}]
    usable = None  # (status, iterations, values) of the first usable, not optimal, answer
    status, ok, error, it = "", False, None, 0
    for opts in attempts:
        left = _DEADLINE.get() - time.perf_counter()
        if left <= 0.0:
            break
        if solver == "CLARABEL" and np.isfinite(left):
            opts = {**opts, "time_limit": left}
        try:
            # a fresh solver: cvxpy's warm start would update the compiled problem's last
            # Clarabel solver in place, keeping the settings of that solve (its time
            # limit, its regularisation) and the state it set up for another plant's data
            prob.solve(solver=solver, warm_start=False, **opts)
        except cp.error.SolverError as exc:
            error, ok = exc, False
            continue
        status, ok = STATUS_MAP.get(prob.status, (str(prob.status), False))
        stats = getattr(prob, "solver_stats", None)
        it = int(stats.num_iters) if stats is not None and stats.num_iters is not None else 0
        if status == "optimal":
            break
        if ok and usable is None:
            usable = (status, it, [(v, v.value) for v in prob.variables()])
    if not ok and usable is not None:
        status, it, values = usable
        ok = True
        for v, val in values:
            v.value = val
    if not ok and time.perf_counter() >= _DEADLINE.get():
        raise SolverError(f"{stage}: the time budget (SynthesisOptions.time_budget) is spent")
    if not ok and not status:
        raise SolverError(
            f"{stage}: cvxpy solver {solver} failed ({error}); try solver='SCS' or "
            "'CLARABEL', or method='riccati'"
        ) from None
    if not ok:
        if status.startswith("infeasible"):
            raise InfeasibleError(
                f"{stage}: the LMI is {status} with {solver}; check stabilisability of "
                "(A, B2) and detectability of (C2, A) with check_assumptions()"
            )
        raise SolverError(
            f"{stage}: {solver} returned status {status!r}; try another solver "
            "(solver='SCS'/'CLARABEL') or method='riccati'"
        )
    return status, it


def _per_shape(build: Callable[..., tuple]) -> Callable[..., tuple]:
    """``build`` cached per argument tuple (a problem's shape) and thread: the LMIs are
    posed with their data as cvxpy parameters (DPP), so a shape is compiled once and later
    solves only substitute values; a compiled problem's parameter values are its state, so
    no two threads share one. The 128 most recent shapes per thread are kept."""
    cached = functools.lru_cache(maxsize=128)(lambda thread, *args: build(*args))

    @functools.wraps(build)
    def get(*args: Any) -> tuple:
        return cached(threading.get_ident(), *args)

    get.cache_clear = cached.cache_clear  # type: ignore[attr-defined]
    return get


def _brl_blocks(pt: Partition, discrete: bool, fi_only: bool) -> list[tuple]:
    """The bounded-real-lemma matrices of the elimination LMIs in ``R`` and ``S``
    (Gahinet & Apkarian 1994, Thm. 4.3; discrete: the formulas of the docs page), after
    the congruence with ``diag(N, I)`` (``N`` the kernel), as data of an affine map: per
    inequality ``(K, G, F)`` with
    ``diag(N, I)^T M(X, g) diag(N, I) = [[mat(K vec(X)) + g G, F], [F^T, -g I]]``
    (``vec``, ``mat`` column-major); only ``R``'s for the full-information problem.

    ``M`` has the leading block ``U X E^T + E X U^T`` (continuous) or ``U X U^T - E X E^T``
    (discrete) with ``-g I`` added to its lower right, ``E = [I; 0]``, ``U = [A; C1]`` and
    ``F = N^T [B1; D11]`` for ``R``, ``U = [A^T; B1^T]`` and ``F = N^T [C1^T; D11^T]`` for
    ``S``. With ``vec(P X Q) = (Q^T kron P) vec(X)`` the map is affine in its data times
    the unknowns (so the LMI is compiled once per shape), and the blocks keep the zero
    structure of the textbook form.
    """
    a, b1, c1, d11 = pt.A, pt.B1, pt.C1, pt.D11
    n = pt.n
    m1, _, p1, _ = pt.dims
    sides = [(_null(np.hstack([pt.B2.T, pt.D12.T])), np.vstack([a, c1]), np.vstack([b1, d11]))]
    if not fi_only:
        sides.append((_null(np.hstack([pt.C2, pt.D21])), np.vstack([a.T, b1.T]),
                      np.vstack([c1.T, d11.T])))
    out = []
    for ker, u, off in sides:
        wu, we = ker.T @ u, ker[:n].T
        k = np.kron(wu, wu) - np.kron(we, we) if discrete else np.kron(we, wu) + np.kron(wu, we)
        out.append((k, -ker[n:].T @ ker[n:], ker.T @ off))
    return out


@_per_shape
def _elimination_problem(n: int, sizes: tuple[tuple[int, int], ...], centring: bool):
    """The elimination problem for kernels and outer blocks of ``sizes`` (one pair per
    inequality of :func:`_brl_blocks`), compiled once: ``(problem, parameters, (R, S, g or
    t))``. The optimum minimises ``g`` at the strictness margin ``eps``; the centring
    problem maximises the margin ``t`` at a fixed level ``g`` with ``R, S <= bound I`` (the
    optimum may lie at infinity when the Riccati solutions are singular)."""
    r = cp.Variable((n, n), symmetric=True)
    s = cp.Variable((n, n), symmetric=True) if len(sizes) > 1 else None
    par: dict[str, Any] = {}
    if centring:
        marg, g = cp.Variable(), cp.Parameter(nonneg=True)
        par["bound"], par["g"] = cp.Parameter(nonneg=True), g
    else:
        g, marg = cp.Variable(nonneg=True), cp.Parameter(nonneg=True)
        par["eps"] = marg
    cons = []
    for i, (x, (k, q)) in enumerate(zip((r, s)[:len(sizes)], sizes, strict=True)):
        if not k:  # (the block is -g I)
            cons.append(g >= marg)
            continue
        kp, gp, fp = cp.Parameter((k * k, n * n)), cp.Parameter((k, k)), cp.Parameter((k, q))
        par[f"K{i}"], par[f"G{i}"], par[f"F{i}"] = kp, gp, fp
        # (at a fixed level G holds g G: a product of two parameters is not affine)
        lead = cp.reshape(kp @ cp.vec(x, order="F"), (k, k), order="F")
        lead = lead + (gp if centring else g * gp)
        cons.append(_sym(cp.bmat([[lead, fp], [fp.T, -g * np.eye(q)]])) << -marg * np.eye(k + q))
    if s is None:
        cons.append(r >> marg * np.eye(n))
    else:
        cons.append(cp.bmat([[r, np.eye(n)], [np.eye(n), s]]) >> marg * np.eye(2 * n))
    if centring:
        cons += [r << par["bound"] * np.eye(n), marg <= 1.0]
        if s is not None:
            cons.append(s << par["bound"] * np.eye(n))
        prob = cp.Problem(cp.Maximize(marg), cons)
    else:
        prob = cp.Problem(cp.Minimize(g), cons)
    return prob, par, (r, s, marg if centring else g)


def _elimination(
    pt: Partition,
    solver: str,
    gamma_fixed: float | None,
    eps: float,
    discrete: bool = False,
    bound: float = 1e4,
    fi_only: bool = False,
) -> tuple[np.ndarray, np.ndarray, float, str, int]:
    """Elimination LMIs (:func:`_brl_blocks`, :func:`_elimination_problem`); ``fi_only``
    keeps only the ``R`` inequality with ``R > 0`` (the full-information problem: the ``S``
    inequality and the coupling are then void)."""
    blocks = _brl_blocks(pt, discrete, fi_only)
    centring = gamma_fixed is not None
    prob, par, (r, s, v) = _elimination_problem(
        pt.n, tuple((gm.shape[0], f.shape[1]) for _, gm, f in blocks), centring)
    for i, (k, gm, f) in enumerate(blocks):
        if gm.shape[0]:
            par[f"K{i}"].value = k
            par[f"G{i}"].value = gamma_fixed * gm if centring else gm
            par[f"F{i}"].value = f
    if centring:
        par["bound"].value, par["g"].value = bound, gamma_fixed
    else:
        par["eps"].value = eps
    status, it = _solve(prob, solver, "elimination LMI" if not centring else "centring LMI")
    if centring and not float(v.value) > 0:
        raise InfeasibleError(f"centring LMI: no strictly feasible (R, S) within the bound "
                              f"{bound:.3g} at gamma = {gamma_fixed:.8g} (margin "
                              f"{float(v.value):.3g})")
    gval = float(gamma_fixed) if centring else float(v.value)
    return np.array(r.value), (None if s is None else np.array(s.value)), gval, status, it


def _closed_loop_data(pt: Partition, r: np.ndarray, s: np.ndarray):
    """The closed loop affine in ``Theta = [[AK, BK], [CK, DK]]`` (``D22 = 0``), in the
    coordinates where the Lyapunov matrix built from ``(R, S)`` is the identity.

    ``X = [[S, N], [N^T, I]]`` with ``N N^T = S - R^{-1}`` (Gahinet & Apkarian 1994); the
    congruence ``X = L L^T`` makes it ``I``, which conditions the controller LMI far
    better (``X`` itself may span 1e6). Returns ``(A0, B, C, B0w, D0w, C0z, D0u)`` with
    ``Acl = A0 + B Theta C``, ``Bcl = B0w + B Theta D0w``, ``Ccl = C0z + D0u Theta C``,
    ``Dcl = D11 + D0u Theta D0w``.
    """
    n, k = pt.n, pt.n
    m1, m2, p1, p2 = pt.dims
    rinv = np.linalg.inv(0.5 * (r + r.T))
    ev, v = np.linalg.eigh(0.5 * (s + s.T) - 0.5 * (rinv + rinv.T))
    nmat = v * np.sqrt(np.clip(ev, 0.0, None))
    x = np.block([[s, nmat], [nmat.T, np.eye(k)]])
    evx, vx = np.linalg.eigh(0.5 * (x + x.T))
    if evx[0] <= 1e-12 * evx[-1]:
        raise SolverError("controller LMI: closed-loop Lyapunov matrix from (R, S) is not "
                          "positive definite (R inaccurate); try another solver")
    lt = (vx * np.sqrt(evx)).T  # L^T, X = L L^T
    lti = vx / np.sqrt(evx)  # L^{-T}
    a0 = lt @ sla.block_diag(pt.A, np.zeros((k, k))) @ lti
    bb = lt @ np.block([[np.zeros((n, k)), pt.B2], [np.eye(k), np.zeros((k, m2))]])
    cc = np.block([[np.zeros((k, n)), np.eye(k)], [pt.C2, np.zeros((p2, k))]]) @ lti
    b0w = lt @ np.vstack([pt.B1, np.zeros((k, m1))])
    d0w = np.vstack([np.zeros((k, m1)), pt.D21])
    c0z = np.hstack([pt.C1, np.zeros((p1, k))]) @ lti
    d0u = np.hstack([np.zeros((p1, k)), pt.D12])
    return a0, bb, cc, b0w, d0w, c0z, d0u


def _closed_loop_brl(pt: Partition, data: tuple, th: Any, g: Any, discrete: bool) -> Any:
    """The bounded real lemma of the closed loop at Lyapunov matrix ``I`` as one symmetric
    block matrix, ``>> 0`` when ``Theta`` achieves ``g`` (discrete:
    ``[[I, Acl, Bcl, 0], [Acl^T, I, 0, Ccl^T], [Bcl^T, 0, g I, Dcl^T], [0, Ccl, Dcl, g I]]``;
    continuous: minus ``[[Acl + Acl^T, Bcl, Ccl^T], [Bcl^T, -g I, Dcl^T], [Ccl, Dcl, -g I]]``).
    ``th`` and ``g`` are cvxpy expressions or numbers."""
    a0, bb, cc, b0w, d0w, c0z, d0u = data
    m1, p1 = pt.B1.shape[1], pt.C1.shape[0]
    nn = a0.shape[0]
    acl = a0 + bb @ th @ cc
    bcl = b0w + bb @ th @ d0w
    ccl = c0z + d0u @ th @ cc
    dcl = pt.D11 + d0u @ th @ d0w
    if discrete:
        z = np.zeros
        m = cp.bmat([[np.eye(nn), acl, bcl, z((nn, p1))],
                     [acl.T, np.eye(nn), z((nn, m1)), ccl.T],
                     [bcl.T, z((m1, nn)), g * np.eye(m1), dcl.T],
                     [z((p1, nn)), ccl, dcl, g * np.eye(p1)]])
    else:
        m = -cp.bmat([[acl + acl.T, bcl, ccl.T],
                      [bcl.T, -g * np.eye(m1), dcl.T],
                      [ccl, dcl, -g * np.eye(p1)]])
    return _sym(m)


def _controller_lmi(
    pt: Partition,
    r: np.ndarray,
    s: np.ndarray,
    solver: str,
    discrete: bool = False,
    theta_weight: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float, str, int]:
    """The controller LMI on the closed-loop Lyapunov matrix built from ``(R, S)``
    (:func:`_closed_loop_data`), minimising gamma. A tiny penalty ``theta_weight
    ||Theta||_F`` selects a moderate realisation and keeps the conic problem bounded (the
    controller variables are otherwise free along directions a near-degenerate ``X`` does
    not constrain). Returns ``(ak, bk, ck, dk, gamma, residual, status, iterations)``, the
    residual being the smallest eigenvalue of the lemma's matrix at the returned point."""
    k = pt.n
    m2, p2 = pt.B2.shape[1], pt.C2.shape[0]
    data = _closed_loop_data(pt, r, s)
    th = cp.Variable((k + m2, k + p2))
    g = cp.Variable(nonneg=True)
    prob = cp.Problem(cp.Minimize(g + theta_weight * cp.norm(th, "fro")),
                      [_closed_loop_brl(pt, data, th, g, discrete) >> 0])
    status, it = _solve(prob, solver, "controller LMI")
    thv, gv = np.array(th.value), float(g.value)
    mval = np.asarray(_closed_loop_brl(pt, data, thv, gv, discrete).value)
    resid = float(np.min(np.linalg.eigvalsh(mval)))
    return thv[:k, :k], thv[:k, k:], thv[k:, :k], thv[k:, k:], gv, resid, status, it


def _cov_explicit(pt: Partition, xv: np.ndarray, yv: np.ndarray, ah: np.ndarray,
                  bh: np.ndarray, ch: np.ndarray, dh: np.ndarray):
    """The controller from the change-of-variables solution (Scherer, Gahinet & Chilali
    1997): ``N M^T = I - X Y`` by an SVD with balanced factors, then the formulas of
    :func:`_cov_controller`."""
    a, b2, c2 = pt.A, pt.B2, pt.C2
    n = pt.n
    u, sv, vt = np.linalg.svd(np.eye(n) - xv @ yv)
    if not sv[-1] > 1e-300 or not np.all(np.isfinite(sv)):
        # (an ill-conditioned I - X Y is not refused here: the reconstructed controller
        # is verified by its closed-loop norm anyway)
        raise SolverError("controller LMI: I - X Y is singular at the centred point; "
                          "try a larger gamma_tol")
    rs = np.sqrt(sv)
    n_mat = u * rs  # N, and M^T = diag(rs) V^T, so that N M^T = I - X Y
    mt = rs[:, None] * vt  # M^T
    mit = vt.T / rs  # M^{-T}
    ni = u.T / rs[:, None]  # N^{-1}
    dk = dh
    ck = (ch - dk @ c2 @ yv) @ mit
    bk = ni @ (bh - xv @ b2 @ dk)
    ak = ni @ (ah - n_mat @ bk @ c2 @ yv - xv @ b2 @ ck @ mt - xv @ (a + b2 @ dk @ c2) @ yv) @ mit
    return ak, bk, ck, dk


class _CovData:
    """The plant data of the change-of-variables LMI as cvxpy parameters, for one shape.

    The products ``L DK R`` of two plant matrices with the controller unknown ``Dhat`` are
    posed as ``kron(R^T, L) vec(Dhat)`` with the Kronecker factor a parameter, so that the
    LMI is affine in the parameters times the unknowns (cvxpy's DPP rules): it is then
    compiled once per shape and only its data change between levels and coordinates.
    """

    def __init__(self, n: int, m1: int, m2: int, p1: int, p2: int, zero: frozenset[str]):
        shapes = {"A": (n, n), "B1": (n, m1), "B2": (n, m2), "C1": (p1, n), "C2": (p2, n),
                  "D11": (p1, m1), "D12": (p1, m2), "D21": (p2, m1)}
        # a matrix that is zero is a constant: the conic data keep its sparsity
        for name, shape in shapes.items():
            setattr(self, name, np.zeros(shape) if name in zero else cp.Parameter(shape))
        self.g, self.bound = cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
        self._kron = {(lft, rgt): cp.Parameter((shapes[lft][0] * shapes[rgt][1], m2 * p2))
                      for lft in ("B2", "D12") for rgt in ("C2", "D21")
                      if lft not in zero and rgt not in zero}

    def set(self, pt: Partition, g: float, bound: float) -> None:
        for name in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21"):
            par = getattr(self, name)
            if isinstance(par, cp.Parameter):
                par.value = getattr(pt, name)
        self.g.value, self.bound.value = g, bound
        for (lft, rgt), k in self._kron.items():
            k.value = np.kron(getattr(pt, rgt).T, getattr(pt, lft))

    def sandwich(self, lft: str, dh: Any, rgt: str) -> Any:
        """``L Dhat R`` for the plant matrices named ``lft``, ``rgt``."""
        shape = (getattr(self, lft).shape[0], getattr(self, rgt).shape[1])
        if (lft, rgt) not in self._kron:
            return np.zeros(shape)
        return cp.reshape(self._kron[(lft, rgt)] @ cp.vec(dh, order="F"), shape, order="F")


def _cov_brl(pd: _CovData, x: Any, y: Any, ah: Any, bh: Any, ch: Any, dh: Any, pv: Any,
             discrete: bool) -> Any:
    """The closed loop's bounded real lemma in the change-of-variables unknowns
    (Scherer, Gahinet & Chilali 1997), as one symmetric matrix that is positive definite
    when the level ``pd.g`` is achieved (:func:`_cov_controller`); ``pv = [[Y, I], [I, X]]``."""
    a, b1, b2, c1, c2 = pd.A, pd.B1, pd.B2, pd.C1, pd.C2
    d11, d12, d21, g = pd.D11, pd.D12, pd.D21, pd.g
    n, m1, p1 = a.shape[0], b1.shape[1], c1.shape[0]
    b2dc2, b2dd21 = pd.sandwich("B2", dh, "C2"), pd.sandwich("B2", dh, "D21")
    d12dc2, d12dd21 = pd.sandwich("D12", dh, "C2"), pd.sandwich("D12", dh, "D21")
    if discrete:
        # Pi^T P Acl Pi, Pi^T P Bcl, Ccl Pi and Dcl in the new variables
        at = cp.bmat([[a @ y + b2 @ ch, a + b2dc2], [ah, x @ a + bh @ c2]])
        bt = cp.vstack([b1 + b2dd21, x @ b1 + bh @ d21])
        ct = cp.hstack([c1 @ y + d12 @ ch, c1 + d12dc2])
        dt_ = d11 + d12dd21
        z2 = np.zeros((2 * n, p1))
        return _sym(cp.bmat([
            [pv, at, bt, z2],
            [at.T, pv, np.zeros((2 * n, m1)), ct.T],
            [bt.T, np.zeros((m1, 2 * n)), g * np.eye(m1), dt_.T],
            [z2.T, ct, dt_, g * np.eye(p1)],
        ]))
    b2c = b2 @ ch
    bc2 = bh @ c2
    m11 = a @ y + y @ a.T + b2c + b2c.T
    m22 = a.T @ x + x @ a + bc2 + bc2.T
    m21 = ah + (a + b2dc2).T
    m31 = (b1 + b2dd21).T
    m32 = (x @ b1 + bh @ d21).T
    m41 = c1 @ y + d12 @ ch
    m42 = c1 + d12dc2
    m43 = d11 + d12dd21
    return -_sym(cp.bmat([
        [m11, m21.T, m31.T, m41.T],
        [m21, m22, m32.T, m42.T],
        [m31, m32, -g * np.eye(m1), m43.T],
        [m41, m42, m43, -g * np.eye(p1)],
    ]))


@_per_shape
def _cov_problem(n: int, m1: int, m2: int, p1: int, p2: int, discrete: bool,
                 zero: frozenset[str]):
    """The change-of-variables problem of one shape, compiled once (:class:`_CovData`):
    ``(problem, data, (t, X, Y, Ahat, Bhat, Chat, Dhat))``."""
    pd = _CovData(n, m1, m2, p1, p2, zero)
    x = cp.Variable((n, n), symmetric=True)
    y = cp.Variable((n, n), symmetric=True)
    ah = cp.Variable((n, n))
    bh = cp.Variable((n, p2))
    ch = cp.Variable((m2, n))
    dh = cp.Variable((m2, p2))
    t = cp.Variable()
    pv = cp.bmat([[y, np.eye(n)], [np.eye(n), x]])
    brl = _cov_brl(pd, x, y, ah, bh, ch, dh, pv, discrete)
    cons = [
        brl >> t * np.eye(brl.shape[0]),
        pv >> t * np.eye(2 * n),
        x << pd.bound * np.eye(n), y << pd.bound * np.eye(n),
        t <= 1.0,
    ]
    return cp.Problem(cp.Maximize(t), cons), pd, (t, x, y, ah, bh, ch, dh)


def _cov_controller(
    pt: Partition,
    solver: str,
    gamma_fixed: float,
    bound: float,
    discrete: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, str, int]:
    """Centred change-of-variables LMI at a fixed level and the explicit controller.

    Scherer, Gahinet & Chilali (1997), ``D22 = 0``, continuous or (``discrete``) discrete
    time (the congruence ``diag(Pi, Pi, I, I)`` of the Schur-complemented discrete bounded
    real lemma ``[[P, P Acl, P Bcl, 0], [., P, 0, Ccl^T], [., ., g I, Dcl^T], [., ., ., g I]]
    > 0``, with ``Pi^T P Pi = [[Y, I], [I, X]]``): with
    ``[[Y, I], [I, X]] > 0`` and the new variables ``(Ahat, Bhat, Chat, Dhat)`` the
    bounded real lemma of the closed loop is linear. At ``gamma_fixed`` the margin ``t`` is
    maximised (``X, Y <= bound I``), which keeps ``I - X Y`` away from singular, and the
    controller follows by linear algebra::

        N M^T = I - X Y              (SVD, balanced factors)
        DK = Dhat,  CK = (Chat - DK C2 Y) M^{-T},  BK = N^{-1} (Bhat - X B2 DK)
        AK = N^{-1} (Ahat - N BK C2 Y - X B2 CK M^T - X (A + B2 DK C2) Y) M^{-T}

    Returns ``(ak, bk, ck, dk, margin, status, iterations, X, Y)``.
    """
    m1, m2, p1, p2 = pt.dims
    zero = frozenset(k for k in ("B1", "C1", "D11", "D12", "D21") if not np.any(getattr(pt, k)))
    prob, pd, (t, x, y, ah, bh, ch, dh) = _cov_problem(pt.n, m1, m2, p1, p2, discrete, zero)
    pd.set(pt, gamma_fixed, bound)
    status, it = _solve(prob, solver, "controller LMI (change of variables)")
    tv = float(t.value)
    if not tv > 0:
        raise InfeasibleError(f"controller LMI: no strictly feasible point within the bound "
                              f"{bound:.3g} at gamma = {gamma_fixed:.8g} (margin {tv:.3g})")
    xv, yv = np.array(x.value), np.array(y.value)
    xv, yv = 0.5 * (xv + xv.T), 0.5 * (yv + yv.T)
    ak, bk, ck, dk = _cov_explicit(pt, xv, yv, np.array(ah.value), np.array(bh.value),
                                   np.array(ch.value), np.array(dh.value))
    return ak, bk, ck, dk, tv, status, it, xv, yv


def _fi_lmi(
    pt: Partition,
    solver: str,
    gamma_fixed: float | None,
    eps: float,
    bound: float = 1e4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, str, int]:
    """Full-information state-feedback LMI (one Lyapunov matrix), continuous time.

    With ``u = F x + L w``, ``Z = F R`` (Bernussou et al. 1989 change of variables) the
    dual bounded real lemma of the closed loop is linear in ``(R, Z, L, gamma)``::

        [[A R + R A^T + B2 Z + Z^T B2^T, B1 + B2 L, (C1 R + D12 Z)^T],
         [(B1 + B2 L)^T,                 -g I,      (D11 + D12 L)^T ],
         [C1 R + D12 Z,                  D11 + D12 L,  -g I         ]] < 0,   R > 0.

    ``gamma_fixed=None`` minimises ``g``; otherwise the margin is maximised at that level
    with ``R <= bound I`` (a centred point, so that ``F = Z R^{-1}`` is well conditioned).
    Returns ``(R, F, L, g, margin, status, iterations)``.
    """
    a, b1, b2, c1 = pt.A, pt.B1, pt.B2, pt.C1
    d11, d12 = pt.D11, pt.D12
    n = pt.n
    m1, m2, p1, _ = pt.dims
    r = cp.Variable((n, n), symmetric=True)
    z = cp.Variable((m2, n))
    lw = cp.Variable((m2, m1))
    if gamma_fixed is None:
        g = cp.Variable(nonneg=True)
        t = None
        marg = eps
    else:
        g = gamma_fixed
        t = cp.Variable()
        marg = t
    b2z = b2 @ z
    bw = b1 + b2 @ lw
    cz = c1 @ r + d12 @ z
    dw = d11 + d12 @ lw
    big = cp.bmat([
        [a @ r + r @ a.T + b2z + b2z.T, bw, cz.T],
        [bw.T, -g * np.eye(m1), dw.T],
        [cz, dw, -g * np.eye(p1)],
    ])
    cons = [_sym(big) << -marg * np.eye(n + m1 + p1), r >> marg * np.eye(n)]
    if t is None:
        obj = cp.Minimize(g)
    else:
        cons += [r << bound * np.eye(n), t <= 1.0]
        obj = cp.Maximize(t)
    prob = cp.Problem(obj, cons)
    status, it = _solve(prob, solver, "full-information LMI" if t is None
                        else "full-information centring LMI")
    tv = eps if t is None else float(t.value)
    if t is not None and not tv > 0:
        raise InfeasibleError(f"full-information LMI: no strictly feasible point within the "
                              f"bound {bound:.3g} at gamma = {gamma_fixed:.8g} (margin {tv:.3g})")
    rv = np.array(r.value)
    rv = 0.5 * (rv + rv.T)
    gv = float(g.value) if t is None else float(gamma_fixed)
    try:
        f = np.linalg.solve(rv, np.array(z.value).T).T  # Z R^{-1}
    except np.linalg.LinAlgError:
        raise SolverError("full-information LMI: R is singular; try a larger gamma_tol") from None
    return rv, f, np.array(lw.value), gv, tv, status, it


def _df_controller(pt: Partition, di: np.ndarray, f: np.ndarray, lw: np.ndarray):
    """Output-feedback controller of a DF problem from full-information gains ``(F, L)``.

    A plant copy driven by ``w^ = D21^{-1} (y - C2 x^)``, ``u = F x^ + L w^``; the error
    ``x - x^`` obeys ``e' = (A - B1 D21^{-1} C2) e`` and is not excited by ``w``, so the
    closed loop has the full-information transfer function.
    """
    a, b1, b2, c2 = pt.A, pt.B1, pt.B2, pt.C2
    ck = f - lw @ di @ c2
    ak = a - b1 @ di @ c2 + b2 @ ck
    bk = (b1 + b2 @ lw) @ di
    dk = lw @ di
    return ak, bk, ck, dk


#: Smallest optimum the back-offs are relative to, in the units of a plant scaled to an
#: optimum of about one: below it the optimum is zero to rounding (an exact cancellation)
#: and a relative back-off would ask for a level no strictly feasible point attains.
ZERO_OPTIMUM = 1e-6


def _df_backoff(pt: Partition, di: np.ndarray, gopt: float, gamma_tol: float, st1: str,
                it: int, gains: Any) -> LmiOutcome:
    """Back-off loop shared by the DF solvers: the first verified controller.

    At ``g1 = gopt (1 + delta)``, ``delta = gamma_tol / 2 * 4^k <= 2e-2``, first the
    optimal point's gains, then a centred point's (one more SDP):
    ``gains(g1, centred) -> (F, L, margin, status, iterations)``. The DF controller
    (:func:`_df_controller`) is accepted when its closed loop verifiably achieves ``g1``.
    """
    last: Exception | None = None
    for delta in 0.5 * gamma_tol * 4.0 ** np.arange(12):
        if delta > 2e-2:
            break
        g1 = max(gopt, ZERO_OPTIMUM) * (1.0 + delta)
        for centred in (False, True):
            try:
                f, lw, tv, st2, i2 = gains(g1, centred)
                it += i2
                ak, bk, ck, dk = _df_controller(pt, di, f, lw)
                nrm = _verified(pt, (ak, bk, ck, dk), g1)
                if nrm is not None:
                    status = "optimal" if st1 == st2 == "optimal" else "optimal_inaccurate"
                    return LmiOutcome(ak, bk, ck, dk, g1, gopt, status, it, tv, nrm)
                last = SolverError(f"full-information controller misses gamma = {g1:.8g}")
            except (SolverError, InfeasibleError, np.linalg.LinAlgError) as exc:
                last = exc
    raise SolverError(f"full-information controller failed at back-offs up to 2e-2 ({last}); "
                      "try solver='SCS', method='riccati' or a larger gamma_tol")


def _lmi_df(pt: Partition, di: np.ndarray, solver: str, gamma_tol: float,
            eps: float) -> LmiOutcome:
    """DF problem: minimise gamma in the full-information LMI, then a centred controller."""
    r, f0, l0, gopt, _, st1, it = _fi_lmi(pt, solver, None, eps)
    bound = 1e2 * max(float(np.max(np.linalg.eigvalsh(r))) if pt.n else 1.0, 1.0)

    def gains(g1: float, centred: bool):
        # the optimal point's gains are often already within the tolerance
        if not centred:
            return f0, l0, eps, st1, 0
        _, f, lw, _, tv, st2, i2 = _fi_lmi(pt, solver, g1, eps, bound)
        return f, lw, tv, st2, i2

    return _df_backoff(pt, di, gopt, gamma_tol, st1, it, gains)


def lmi_df_discrete(pt: Partition, di: np.ndarray, *, solver: str = "CLARABEL",
                    gamma_tol: float = 1e-4, eps: float = 1e-9) -> LmiOutcome:
    """Discrete disturbance-feedforward problem: one-Lyapunov-matrix LMI, explicit gains.

    1. the full-information elimination LMI in discrete time (only the ``R`` inequality of
       Gahinet & Apkarian 1994 with ``R > 0``), minimising gamma;
    2. at ``g1 = gamma (1 + delta)`` the optimal ``R`` (strictly feasible at every
       ``g1 > gopt``: the LMI is monotone in gamma), else a centred one;
       ``P = g1 R^{-1}`` satisfies the strict discrete bounded-real Riccati inequality and
       gives the full-information gains (Green & Limebeer 1995, ch. 11)
       ``u = F x + L w``::

           H = [D11 D12]^T [D11 D12] - diag(g1^2 I, 0) + [B1 B2]^T P [B1 B2]
           F = -H_uu^{-1} (B2^T P A + D12^T C1),   L = -H_uu^{-1} H_uw;

    3. the DF controller (:func:`_df_controller`), accepted when its closed loop verifiably
       achieves ``g1`` (else ``delta`` grows, bounded; :func:`_df_backoff`).

    ``pt`` should be scaled (states and ``z``) so that gamma is about one.
    """
    su = 1.0 / np.maximum(np.linalg.norm(np.vstack([pt.B2, pt.D12]), axis=0), 1e-300)
    sp = pt.replace(B2=pt.B2 * su, D12=pt.D12 * su)
    r, _, gopt, st1, it = _elimination(sp, solver, None, eps, True, fi_only=True)
    bound = 1e2 * max(float(np.max(np.linalg.eigvalsh(r))) if pt.n else 1.0, 1.0)
    a, b1, b2, c1, d11, d12 = sp.A, sp.B1, sp.B2, sp.C1, sp.D11, sp.D12
    m1 = b1.shape[1]
    bb = np.hstack([b1, b2])
    db = np.hstack([d11, d12])

    def gains(g1: float, centred: bool):
        rc, st2, i2 = r, st1, 0
        if centred:
            rc, _, _, st2, i2 = _elimination(sp, solver, g1, eps, True, bound=bound,
                                             fi_only=True)
        pm = g1 * np.linalg.inv(0.5 * (rc + rc.T))
        h = db.T @ db + bb.T @ pm @ bb
        h[:m1, :m1] -= g1 * g1 * np.eye(m1)
        huu = 0.5 * (h[m1:, m1:] + h[m1:, m1:].T)
        f = -np.linalg.solve(huu, b2.T @ pm @ a + d12.T @ c1)
        lw = -np.linalg.solve(huu, h[m1:, :m1])
        return f, lw, 0.0, st2, i2

    out = _df_backoff(sp, di, gopt, gamma_tol, st1, it, gains)
    # back to the caller's u: u = su u'
    return replace(out, ck=su[:, None] * out.ck, dk=su[:, None] * out.dk)


def _verified_cov(pt: Partition, solver: str, g1: float, bound: float, discrete: bool):
    """The centred change-of-variables controller at ``g1`` (:func:`_cov_controller`, whose
    errors it raises) as ``(best, X, Y, iterations)``: ``best`` in the layout of
    :func:`_reconstruct` when its closed loop verifiably achieves ``g1``, else ``None``."""
    ak, bk, ck, dk, tv, st, it, xv, yv = _cov_controller(pt, solver, g1, bound, discrete)
    nrm = _verified(pt, (ak, bk, ck, dk), g1)
    return (None if nrm is None else (ak, bk, ck, dk, g1, tv, st, 0, nrm)), xv, yv, it


def _backoff_scan(pt: Partition, solver: str, gopt: float, gamma_tol: float, discrete: bool,
                  rs_bound: float):
    """The first centred change-of-variables controller that verifies, at ``gopt (1 +
    delta)`` with ``delta`` from ``gamma_tol / 2`` growing 4x up to 2e-2 (the solver's
    ``gopt`` may be slightly optimistic, and the centring LMI is only strictly feasible
    some way above the optimum). The smallest verified back-off is the start of
    :func:`_homotopy`, which approaches the optimum from there in coordinates that follow
    the growth of ``(X, Y)``. Returns ``(best, start, last error, iterations)``, ``start =
    (delta, X, Y)``."""
    last, it2 = None, 0
    delta = 0.5 * gamma_tol
    while delta <= 2e-2:
        g1 = max(gopt, ZERO_OPTIMUM) * (1.0 + delta)
        try:
            cand, xv, yv, i3 = _verified_cov(pt, solver, g1, rs_bound, discrete)
            it2 += i3
            if cand is not None:
                return cand, (delta, xv, yv), last, it2
            last = SolverError(f"reconstructed controller misses gamma = {g1:.8g}")
        except (SolverError, InfeasibleError) as exc:
            last = exc
        delta *= 4.0
    return None, None, last, it2


def _homotopy(pt: Partition, solver: str, gopt: float, gamma_tol: float, discrete: bool,
              good: float, best: tuple, start: tuple):
    """From the best verified point towards ``gopt``: the change-of-variables LMI re-posed
    where the last centred ``(Y, X)`` are equal and diagonal, at a 4x (else 2x) smaller
    back-off. Where the optimum lies at infinity ``X, Y`` grow like ``1/delta``; each step
    then sees only the growth since the previous one, and is bounded by it: ``X, Y <=
    fac sigma I`` for a back-off divided by ``fac`` (``sigma`` the last balanced values).
    The maximal-margin point lies on the bound, so a looser bound lets one step jump to a
    controller of far higher gain than its level needs, one whose closed loop (and map
    back through the caller's reductions) loses to rounding more than the level gained.
    Returns ``(best, last error, iterations)``."""
    cur, last, it2 = pt, None, 0
    while start is not None and best[8] > good:
        d0, xv, yv = start
        tt = balanced_pair(yv, xv, 0.0)
        start = None
        if tt is None:
            break
        nb = similarity(cur, *tt)
        # balanced values sqrt(eig(Y X)); the next point may grow by the back-off's ratio
        sig = float(np.sqrt(np.max(np.abs(np.linalg.eigvals(yv @ xv)))))
        for fac in (4.0, 2.0):
            if d0 / fac < 0.25 * gamma_tol:
                break
            g1 = gopt * (1.0 + d0 / fac)
            try:
                cand, xn, yn, i3 = _verified_cov(nb, solver, g1, fac * max(sig, 1.0), discrete)
            except (SolverError, InfeasibleError) as exc:
                last = exc
                continue
            it2 += i3
            if cand is not None:
                if cand[8] < best[8]:
                    best = cand
                start, cur = (d0 / fac, xn, yn), nb
                break
    return best, last, it2


def _lyapunov_fallback(pt: Partition, r: np.ndarray, s: np.ndarray, gopt: float, solver: str,
                       gamma_tol: float, eps: float, discrete: bool, good: float,
                       rs_bound: float, best: tuple | None):
    """The controller LMI on the closed-loop Lyapunov matrix built from ``(R, S)``: the
    optimal pair, then centred ones at increasing (bounded) back-offs, only at levels below
    the best verified norm (the lemma's optimum at a centred pair lies near that pair's
    level: its margin is all the controller can trade). Returns ``(best, last error,
    iterations, centring status)``."""
    last, it2, st2 = None, 0, None
    for delta in sorted({0.0, 0.5 * gamma_tol, 1e-4, 1e-3, 3e-3, 1e-2}):
        if delta and best is not None and gopt * (1.0 + delta) >= best[8]:
            break
        try:
            r2, s2 = r, s
            if delta:
                r2, s2, _, st2, i2 = _elimination(pt, solver, gopt * (1.0 + delta), eps,
                                                  discrete, bound=rs_bound)
                it2 += i2
        except (SolverError, InfeasibleError) as exc:
            last = exc
            continue
        out = None
        try:
            for tw in (1e-10, 1e-6, 1e-3):  # a larger penalty where the solver fails
                try:
                    out = _controller_lmi(pt, r2, s2, solver, discrete, theta_weight=tw)
                    break
                except SolverError as exc:
                    last = exc
        except InfeasibleError as exc:
            last = exc
        if out is None:
            continue
        it2 += out[7]
        nrm = _verified(pt, out, out[4])
        if nrm is None:
            last = SolverError(f"controller LMI's controller misses its bound {out[4]:.8g}")
            continue
        if best is None or nrm < best[8]:
            best = (*out, nrm)
        if best[8] <= good:
            break
    return best, last, it2, st2


def _descend(pt: Partition, solver: str, gopt: float, gamma_tol: float, discrete: bool,
             rs_bound: float, best: tuple) -> tuple[tuple, int]:
    """Levels below a verified norm that undercuts the elimination optimum ``gopt``.

    Where the optimal ``(R, S)`` are unbounded the SDP's optimum can lie above the infimum
    (:func:`~spatial_hinf.synthesis.strategies._lmi_answer`); a verified norm below
    ``gopt (1 - gamma_tol)`` proves that it does here, and that the change-of-variables
    LMI has room below that optimum. The LMI is then posed at ``(1 - d)`` times the best
    verified norm, ``d`` from ``gamma_tol / 2`` growing 4x while each level verifies (the
    schedule of :func:`_backoff_scan`, downwards). Returns ``(best, iterations)``."""
    it2 = 0
    if not best[8] < gopt * (1.0 - gamma_tol):
        return best, it2
    d = 0.5 * gamma_tol
    while d <= 2e-2:
        g1 = best[8] * (1.0 - d)
        try:
            cand, _, _, i3 = _verified_cov(pt, solver, g1, rs_bound, discrete)
        except (SolverError, InfeasibleError):
            break
        it2 += i3
        if cand is None or not cand[8] < best[8]:
            break
        best = cand
        d *= 4.0
    return best, it2


def _reconstruct(pt: Partition, r: np.ndarray, s: np.ndarray, gopt: float, st1: str,
                 solver: str, gamma_tol: float, eps: float, discrete: bool,
                 good: float) -> tuple[tuple | None, Exception | None, int, str]:
    """The best verified controller from the elimination solution ``(R, S)`` at ``gopt``.

    Step 2 of the module docstring (:func:`_backoff_scan`, :func:`_homotopy`, then
    :func:`_lyapunov_fallback`; these stop once a controller reaches ``good``), then
    :func:`_descend`. Returns
    ``(best, last error, iterations, centring status)``, ``best`` as
    ``(ak, bk, ck, dk, level, residual, status, iterations, norm)`` or ``None``.
    """
    # centring bound relative to the (balanced) solution's scale
    rs_bound = 1e2 * max(float(np.max(np.linalg.eigvalsh(r))),
                         float(np.max(np.linalg.eigvalsh(s))), 1.0)
    best, start, last, it2 = _backoff_scan(pt, solver, gopt, gamma_tol, discrete, rs_bound)
    if start is not None:
        best, last_h, it_h = _homotopy(pt, solver, gopt, gamma_tol, discrete, good, best, start)
        last, it2 = last_h or last, it2 + it_h
    st2 = st1
    if best is None or best[8] > good:
        best, last_f, it_f, st_f = _lyapunov_fallback(pt, r, s, gopt, solver, gamma_tol, eps,
                                                      discrete, good, rs_bound, best)
        last, it2, st2 = last_f or last, it2 + it_f, st_f or st1
    if best is not None:
        best, it_d = _descend(pt, solver, gopt, gamma_tol, discrete, rs_bound, best)
        it2 += it_d
    return best, last, it2, st2


def _scaled_elimination(pt: Partition, solver: str, eps: float, discrete: bool):
    """The elimination optimum with ``u``, ``y`` scaled to unit columns/rows (the kernels
    are invariant; the controller matrices become O(1)) and ``z`` by the optimum when it
    is far from one (the centring LMIs' absolute margins need an optimum of order one).

    Returns ``(su, sy, zs, (pt, R, S, gopt, status), iterations)``: the ``u``/``y``
    scalings and ``z`` divisor to undo, and the solution on the scaled plant ``pt``.
    """
    su = 1.0 / np.maximum(np.linalg.norm(np.vstack([pt.B2, pt.D12]), axis=0), 1e-300)
    sy = 1.0 / np.maximum(np.linalg.norm(np.hstack([pt.C2, pt.D21]), axis=1), 1e-300)
    pt0 = pt
    pt = pt.replace(B2=pt.B2 * su, D12=pt.D12 * su, C2=sy[:, None] * pt.C2,
                    D21=sy[:, None] * pt.D21)
    try:
        r, s, gopt, st1, it1 = _elimination(pt, solver, None, eps, discrete)
    except SolverError:
        # the kernels are the same subspaces either way: the unscaled basis is the one the
        # caller's balancing prepared
        pt, su, sy = pt0, np.ones(pt0.B2.shape[1]), np.ones(pt0.C2.shape[0])
        r, s, gopt, st1, it1 = _elimination(pt, solver, None, eps, discrete)
    zs = 1.0
    if 0.0 < gopt and not 1e-2 <= gopt <= 1e2:
        try:
            pz = pt.replace(C1=pt.C1 / gopt, D11=pt.D11 / gopt, D12=pt.D12 / gopt)
            r2, s2, g2, st2, i2 = _elimination(pz, solver, None, eps, discrete)
            zs, pt, r, s, st1, gopt, it1 = gopt, pz, r2, s2, st2, g2, it1 + i2
        except (SolverError, InfeasibleError):
            pass
    return su, sy, zs, (pt, r, s, gopt, st1), it1


def _balanced_sets(first: tuple, solver: str, eps: float, discrete: bool, max_rebalance: int,
                   gamma_tol: float) -> tuple[list, int]:
    """Self-balancing: the LMIs re-posed where the solver's own ``(R, S)`` are equal and
    diagonal (the controller maps ``y`` to ``u``, so the plant's state coordinates do not
    enter it), first while the spread of ``(R, S)`` shrinks, then from there while gamma
    falls: where the Riccati solutions are singular the optimal ``(R, S)`` lie at
    infinity and their spread grows while gamma falls, so the first growth is no stop.

    Returns ``(sets, iterations)``: the ``(pt, R, S, gopt, status)`` to reconstruct from,
    the last (lowest gamma) coordinates first, then the spread rule's (bounded ``R, S``).
    """
    it = 0

    def rebalanced(cur):
        if _spread(cur[1], cur[2]) < 1e2:
            return None
        tt = balanced_pair(cur[1], cur[2], 0.0)
        if tt is None:
            return None
        nb = similarity(cur[0], *tt)
        try:
            return (nb, *_elimination(nb, solver, None, eps, discrete))
        except (SolverError, InfeasibleError):
            return None

    cur, nxt = first, None
    for _ in range(max_rebalance):
        nxt = rebalanced(cur)
        if nxt is None:
            break
        it += nxt[5]
        if _spread(nxt[1], nxt[2]) >= _spread(cur[1], cur[2]) or nxt[3] > cur[3]:
            break  # keep the coordinates that gave the lowest gamma
        cur, nxt = nxt[:5], None
    sets = [cur]
    for k in range(max_rebalance if nxt is not None else 0):
        if k:
            nxt = rebalanced(cur)
            if nxt is None:
                break
            it += nxt[5]
        if not nxt[3] < cur[3] or (cur[4] == "optimal" and nxt[4] != "optimal"):
            break
        gain, cur = cur[3] - nxt[3], nxt[:5]
        if gain <= 0.1 * gamma_tol * cur[3]:
            break
    if cur[3] < sets[0][3] * (1.0 - 0.5 * gamma_tol):
        sets.insert(0, cur)
    return sets, it


def lmi_continuous(
    pt: Partition,
    *,
    solver: str = "CLARABEL",
    gamma_tol: float = 1e-4,
    eps: float = 1e-9,
    discrete: bool = False,
    max_rebalance: int = 3,
    structure: str = "auto",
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
        Strictness margin of the elimination LMIs (a strict inequality keeps the optimal
        point in the interior, where the controller reconstruction is well defined).
    discrete : bool
        Use the discrete-time bounded real lemma (docs "How hinfsyn works" formulas) instead of
        the continuous one; ``pt`` is then a discrete plant.
    max_rebalance : int
        Maximal number of re-solves in self-balanced coordinates, per rule (step 1 above).
    structure : {"auto", "general"}
        ``"auto"`` solves continuous disturbance-feedforward plants with one Lyapunov
        matrix; ``"general"`` always uses the elimination LMIs.

    Returns
    -------
    LmiOutcome

    Raises
    ------
    SolverError, InfeasibleError
        Mapped from the cvxpy status through :data:`STATUS_MAP`.
    """
    if not discrete:
        di = disturbance_feedforward(pt)
        if di is not None and structure == "auto":
            return _lmi_df(pt, di, solver, gamma_tol, eps)
    seen: list = []
    token = _VERIFIED.set(seen)
    try:
        out, (su, sy, zs) = _elimination_synthesis(pt, solver, gamma_tol, eps, discrete,
                                                   max_rebalance)
    finally:
        _VERIFIED.reset(token)
    # every verified controller, in the outcome's units: where the map back to the
    # caller's plant is exact only in exact arithmetic (a high-gain controller of a Tustin
    # image), the certificate there can still accept one the best does not pass
    others = sorted((((a, b * sy[None, :], su[:, None] * c, su[:, None] * d * sy[None, :]),
                      nrm * zs) for a, b, c, d, nrm in seen), key=lambda e: e[1])
    return replace(out, others=tuple(e for e in others if e[1] > out.norm))


def _elimination_synthesis(pt: Partition, solver: str, gamma_tol: float, eps: float,
                           discrete: bool, max_rebalance: int) -> tuple[LmiOutcome, tuple]:
    """Steps 1-2 of the module docstring (:func:`lmi_continuous`): the outcome and the
    ``u``, ``y`` scalings and ``z`` divisor of :func:`_scaled_elimination` it undid."""
    su, sy, zs, first, it1 = _scaled_elimination(pt, solver, eps, discrete)
    sets, it_b = _balanced_sets(first, solver, eps, discrete, max_rebalance, gamma_tol)
    it1 += it_b
    st1 = first[4]
    gopt = min(x[3] for x in sets)
    good = gopt * (1.0 + max(gamma_tol, 1e-6))
    best, last, it2, st2 = None, None, 0, st1
    for pt_k, r_k, s_k, g_k, st_k in sets:
        # (each set judged against its own optimum: the spread rule's as before)
        b_k, last_k, i_k, st2_k = _reconstruct(pt_k, r_k, s_k, g_k, st_k, solver, gamma_tol,
                                               eps, discrete,
                                               g_k * (1.0 + max(gamma_tol, 1e-6)))
        it2 += i_k
        last = last_k if last_k is not None else last
        if b_k is not None and (best is None or b_k[8] < best[8]):
            best, st1, st2 = b_k, st_k, st2_k
        if best is not None and best[8] <= good:
            break
    if best is None:
        raise SolverError(
            f"controller reconstruction failed at back-offs up to 1e-2 ({last}); try "
            "solver='SCS', method='riccati' or a larger gamma_tol"
        )
    ak, bk, ck, dk, gk, resid, st3, it3, nrm = best
    bk = bk * sy[None, :]
    ck = su[:, None] * ck
    dk = su[:, None] * dk * sy[None, :]
    statuses = [st1, st2, st3]
    status = "optimal" if all(x == "optimal" for x in statuses) else "optimal_inaccurate"
    return LmiOutcome(ak, bk, ck, dk, gk * zs, gopt * zs, status, it1 + it2 + it3, resid,
                      nrm * zs), (su, sy, zs)
