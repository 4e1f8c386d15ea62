"""Two-Riccati (Glover-Doyle) H-infinity gamma-iteration in continuous time.

Works on a continuous-time :class:`~spatial_hinf.synthesis._common.Partition` with
``D22 = 0`` (the caller removes ``D22`` and maps discrete plants to continuous time
with the exact bilinear map). General ``D11`` is handled by the formulas of Glover &
Doyle (1988) in the form of Zhou, Doyle & Glover, *Robust and Optimal Control*
(1996), Theorem 17.1 (the "general H-infinity solutions"): after unitary changes of
``w``, ``z`` and invertible changes of ``u``, ``y`` so that ``D12 = [0; I]`` and
``D21 = [0 I]``, the Hamiltonians carry ``D11`` in the indefinite weights ``R``,
``R~``, and the central controller has a non-zero feedthrough ``D^_11``.

A rank-deficient ``D12`` or ``D21`` (singular problem) is regularised by appending
the outputs ``eps u`` to ``z`` and the inputs ``eps w_e`` to ``y``; the achieved
norm of the *original* plant is certified afterwards by the caller.

References
----------
K. Glover and J. C. Doyle, "State-space formulae for all stabilizing controllers that
satisfy an H-infinity norm bound and relations to risk sensitivity", Systems & Control
Letters 11 (1988) 167-172.
K. Zhou, J. C. Doyle and K. Glover, *Robust and Optimal Control*, Prentice Hall 1996,
Sec. 17.1-17.3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import InfeasibleError
from ._common import Partition, balance_states

__all__ = ["riccati_continuous", "RiccatiOutcome", "rank_deficient"]

_MAX_BRACKET = 60
_MAX_BISECT = 80


@dataclass(frozen=True)
class RiccatiOutcome:
    """Result of the continuous-time gamma-iteration (controller in plant coordinates).

    The central controller is returned in descriptor form ``ek xk' = ak xk + bk y``,
    ``u = ck xk + dk y`` with ``ek = I - Y X / gamma^2`` (singular at the optimum).
    """

    ek: np.ndarray
    ak: np.ndarray
    bk: np.ndarray
    ck: np.ndarray
    dk: np.ndarray
    gamma: float
    gamma_lower: float | None
    iterations: int
    regularised: bool
    x: np.ndarray
    y: np.ndarray


@dataclass(frozen=True)
class _Normalised:
    pt: Partition
    tu: np.ndarray  # u = tu u'
    ty: np.ndarray  # y' = ty y
    d_bound: float  # condition (i) of ZDG Thm 17.1
    m1: int
    p1: int


def _normalise(pt: Partition) -> _Normalised:
    m1, m2, p1, p2 = pt.dims
    u, s, vt = np.linalg.svd(pt.D12, full_matrices=True)
    uz = np.hstack([u[:, m2:], u[:, :m2]])
    tu = vt.T / s
    u2, s2, v2t = np.linalg.svd(pt.D21, full_matrices=True)
    vw = np.hstack([v2t[p2:, :].T, v2t[:p2, :].T])
    ty = (u2 / s2).T
    npt = pt.replace(
        B1=pt.B1 @ vw,
        B2=pt.B2 @ tu,
        C1=uz.T @ pt.C1,
        C2=ty @ pt.C2,
        D11=uz.T @ pt.D11 @ vw,
        D12=uz.T @ pt.D12 @ tu,
        D21=ty @ pt.D21 @ vw,
        D22=np.zeros((p2, m2)),
    )
    d11 = npt.D11
    a1, b1 = p1 - m2, m1 - p2
    top = d11[:a1, :]  # [D1111 D1112]
    left = d11[:, :b1]  # [D1111; D1121]
    bound = 0.0
    if top.size:
        bound = max(bound, float(np.linalg.norm(top, 2)))
    if left.size:
        bound = max(bound, float(np.linalg.norm(left, 2)))
    return _Normalised(npt, tu, ty, bound, m1, p1)


def _ric(h: np.ndarray, n: int) -> tuple[np.ndarray | None, str]:
    """``Ric(H)`` via the ordered real Schur form; ``None`` and a reason if not in dom(Ric)."""
    hn = max(1.0, float(np.linalg.norm(h, 1)))
    try:
        t, z, sdim = sla.schur(h, output="real", sort="lhp")
    except (np.linalg.LinAlgError, ValueError):
        return None, "Schur decomposition failed"
    ev = sla.eigvals(t) if t.size else np.zeros(0)
    rad = float(np.max(np.abs(ev))) if ev.size else 0.0
    # eigenvalue on the imaginary axis, relative to its own size (a well-scaled H has
    # eigenvalues from the slow rigid-body modes to 2/Ts; an absolute test fails there)
    if ev.size and np.any(np.abs(ev.real) <= 1e-10 * np.maximum(np.abs(ev), 1e-8 * rad)):
        return None, "Hamiltonian eigenvalue on the imaginary axis"
    del hn
    if sdim != n:
        return None, f"{sdim} stable Hamiltonian eigenvalues, expected {n}"
    x1, x2 = z[:n, :n], z[n:, :n]
    if np.linalg.cond(x1) > 1e12:
        return None, "stable subspace not complementary (X1 singular)"
    x = np.linalg.solve(x1.T, x2.T).T
    return 0.5 * (x + x.T), ""


def _test_gamma(nz: _Normalised, gamma: float) -> tuple[tuple | None, str]:
    """Admissibility at ``gamma`` (ZDG Thm 17.1 (i)-(iv) plus closed-loop stability)."""
    pt = nz.pt
    m1, m2, p1, p2 = pt.dims
    n = pt.n
    if gamma <= nz.d_bound * (1 + 1e-12):
        return None, "gamma below the D11 bound"
    a, b1, b2, c1, c2 = pt.A, pt.B1, pt.B2, pt.C1, pt.C2
    d11, d12, d21 = pt.D11, pt.D12, pt.D21
    g2 = gamma * gamma
    b = np.hstack([b1, b2])
    c = np.vstack([c1, c2])
    d1d = np.hstack([d11, d12])
    dd1 = np.vstack([d11, d21])
    r = d1d.T @ d1d
    r[:m1, :m1] -= g2 * np.eye(m1)
    rt = dd1 @ dd1.T
    rt[:p1, :p1] -= g2 * np.eye(p1)
    try:
        ri = np.linalg.inv(r)
        rti = np.linalg.inv(rt)
    except np.linalg.LinAlgError:
        return None, "R singular"
    hx = np.block([[a, np.zeros((n, n))], [-c1.T @ c1, -a.T]]) - np.vstack(
        [b, -c1.T @ d1d]
    ) @ ri @ np.hstack([d1d.T @ c1, b.T])
    x, why = _ric(hx, n)
    if x is None:
        return None, "X: " + why
    jy = np.block([[a.T, np.zeros((n, n))], [-b1 @ b1.T, -a]]) - np.vstack(
        [c.T, -b1 @ dd1.T]
    ) @ rti @ np.hstack([dd1 @ b1.T, c])
    y, why = _ric(jy, n)
    if y is None:
        return None, "Y: " + why
    xs = max(1.0, float(np.max(np.abs(x)))) if x.size else 1.0
    ys = max(1.0, float(np.max(np.abs(y)))) if y.size else 1.0
    if n and np.min(np.linalg.eigvalsh(x)) < -1e-9 * xs:
        return None, "X not positive semidefinite"
    if n and np.min(np.linalg.eigvalsh(y)) < -1e-9 * ys:
        return None, "Y not positive semidefinite"
    rho = float(np.max(np.abs(np.linalg.eigvals(x @ y)))) if n else 0.0
    if rho >= g2 * (1 - 1e-10):
        return None, "rho(XY) >= gamma^2"
    # central controller, ZDG (17.x): F, L and the D^ blocks
    f = -ri @ (d1d.T @ c1 + b.T @ x)
    lg = -(b1 @ dd1.T + y @ c.T) @ rti
    a1, b1n = p1 - m2, m1 - p2
    f2 = f[m1:, :]
    f12 = f[b1n:m1, :]
    l2 = lg[:, p1:]
    l12 = lg[:, a1:p1]
    d1111 = d11[:a1, :b1n]
    d1112 = d11[:a1, b1n:]
    d1121 = d11[a1:, :b1n]
    d1122 = d11[a1:, b1n:]
    ga = g2 * np.eye(a1) - d1111 @ d1111.T
    gb = g2 * np.eye(b1n) - d1111.T @ d1111
    dh11 = -d1121 @ d1111.T @ np.linalg.solve(ga, d1112) - d1122 if a1 else -d1122
    m12 = np.eye(m2) - (d1121 @ np.linalg.solve(gb, d1121.T) if b1n else 0.0)
    m21 = np.eye(p2) - (d1112.T @ np.linalg.solve(ga, d1112) if a1 else 0.0)
    try:
        dh12 = np.linalg.cholesky(0.5 * (m12 + m12.T))
        dh21 = np.linalg.cholesky(0.5 * (m21 + m21.T)).T
    except np.linalg.LinAlgError:
        return None, "D^12 or D^21 not positive"
    # descriptor form E = Z^{-1} = I - Y X / gamma^2 (no inversion: near the optimum E is
    # singular and the controller has a pole "at infinity", ZDG Sec. 17.1 remark)
    e = np.eye(n) - (y @ x) / g2
    bt2 = (b2 + l12) @ dh12  # = E B^2
    ch2 = -dh21 @ (c2 + f12)
    bt1 = -l2 + bt2 @ np.linalg.solve(dh12, dh11)  # = E B^1
    ch1 = f2 + dh11 @ np.linalg.solve(dh21, ch2)
    at = e @ (a + b @ f) + bt1 @ np.linalg.solve(dh21, ch2)  # = E A^
    ek, ak, bk, ck, dk = e, at, bt1, ch1, dh11
    # closed-loop stability (D22 = 0 in normalised coordinates): generalized eigenvalues of
    # the descriptor closed loop diag(I, E) [x; xk]' = Acl [x; xk]
    acl = np.block([[a + b2 @ dk @ c2, b2 @ ck], [bk @ c2, ak]])
    ecl = sla.block_diag(np.eye(n), ek)
    if n:
        lam = sla.eigvals(acl, ecl)
        lam = lam[np.isfinite(lam)]
        if lam.size and np.max(lam.real) >= 0:
            return None, "central controller does not stabilise"
    return (ek, ak, bk, ck, dk, x, y), ""


def rank_deficient(pt: Partition, rtol: float = 1e-8) -> tuple[bool, bool]:
    """Whether ``D12`` (column rank) and ``D21`` (row rank) are numerically deficient.

    Scale invariant: ``sigma_min(D12)`` is compared with the high-frequency size of
    ``P12``, ``||C1|| ||B2|| / ||A|| + ||D12||`` (and dually for ``D21``).
    """
    m1, m2, p1, p2 = pt.dims
    an = max(float(np.linalg.norm(pt.A, 2)) if pt.n else 0.0, 1e-300)
    sc12 = float(np.linalg.norm(pt.C1, 2) * np.linalg.norm(pt.B2, 2)) / an + float(
        np.linalg.norm(pt.D12, 2))
    sc21 = float(np.linalg.norm(pt.C2, 2) * np.linalg.norm(pt.B1, 2)) / an + float(
        np.linalg.norm(pt.D21, 2))
    s12 = np.linalg.svd(pt.D12, compute_uv=False)
    s21 = np.linalg.svd(pt.D21, compute_uv=False)
    bad12 = p1 < m2 or s12.size < m2 or s12.min() <= rtol * max(sc12, 1e-300)
    bad21 = m1 < p2 or s21.size < p2 or s21.min() <= rtol * max(sc21, 1e-300)
    return bool(bad12), bool(bad21)


def riccati_continuous(
    pt: Partition,
    *,
    gamma_tol: float = 1e-4,
    regularisation: float = 1e-6,
    gamma_start: float | None = None,
    gamma_fixed: float | None = None,
) -> RiccatiOutcome:
    """Glover-Doyle gamma-iteration (geometric bisection, bounded steps), continuous time.

    Parameters
    ----------
    pt : Partition
        Continuous-time plant with ``D22 = 0`` (well scaled by the caller).
    gamma_tol : float
        Relative width ``hi/lo - 1`` at which the bisection stops.
    regularisation : float
        Relative size of the ``eps`` augmentation used when ``D12``/``D21`` are rank
        deficient. If the search fails on a regularised problem it is retried with
        ``eps`` 100 and 1000 times larger, then 1e-2 and 1e-8 (bounded; the final gamma is
        certified anyway).
    gamma_start : float, optional
        First gamma tried (e.g. a known upper bound).
    gamma_fixed : float, optional
        Only build the central controller at this gamma (no search).

    Returns
    -------
    RiccatiOutcome
        Controller in the coordinates of ``pt`` (``u = K y``).

    Raises
    ------
    InfeasibleError
        If no admissible gamma is found within the bounded search.
    """
    sing = any(rank_deficient(pt))
    regs = (regularisation,)
    if sing:
        regs += tuple(x for x in (1e2 * regularisation, 1e3 * regularisation, 1e-2, 1e-8)
                      if x != regularisation)
    err: InfeasibleError | None = None
    for reg in regs:
        try:
            return _riccati_search(pt, gamma_tol=gamma_tol, regularisation=reg,
                                   gamma_start=gamma_start, gamma_fixed=gamma_fixed)
        except InfeasibleError as exc:
            err = exc
    assert err is not None
    raise err


def _riccati_search(
    pt: Partition,
    *,
    gamma_tol: float = 1e-4,
    regularisation: float = 1e-6,
    gamma_start: float | None = None,
    gamma_fixed: float | None = None,
) -> RiccatiOutcome:
    """Glover-Doyle gamma-iteration (geometric bisection, bounded steps), continuous time.

    Parameters
    ----------
    pt : Partition
        Continuous-time plant with ``D22 = 0`` (well scaled by the caller).
    gamma_tol : float
        Relative width ``hi/lo - 1`` at which the bisection stops.
    regularisation : float
        Relative size of the ``eps`` augmentation used when ``D12``/``D21`` are rank
        deficient.
    gamma_start : float, optional
        First gamma tried (e.g. a known upper bound).
    gamma_fixed : float, optional
        Only build the central controller at this gamma (no search).

    Returns
    -------
    RiccatiOutcome
        Controller in the coordinates of ``pt`` (``u = K y``).

    Raises
    ------
    InfeasibleError
        If no admissible gamma is found within the bounded search.
    """
    m1, m2, p1, p2 = pt.dims
    regularised = False
    s12 = np.linalg.svd(pt.D12, compute_uv=False)
    s21 = np.linalg.svd(pt.D21, compute_uv=False)
    scale = max(
        1e-300,
        float(np.linalg.norm(np.hstack([pt.C1, pt.D11, pt.D12]), 2)),
        float(np.linalg.norm(np.vstack([pt.B1, pt.D11, pt.D21]), 2)),
    )
    sing12, sing21 = rank_deficient(pt)
    work = pt
    if sing12:
        eps = regularisation * max(1e-300, float(np.linalg.norm(pt.C1, 2)))
        work = work.replace(
            C1=np.vstack([work.C1, np.zeros((m2, work.n))]),
            D11=np.vstack([work.D11, np.zeros((m2, work.D11.shape[1]))]),
            D12=np.vstack([work.D12, eps * np.eye(m2)]),
        )
        regularised = True
    if sing21:
        eps = regularisation * max(1e-300, float(np.linalg.norm(pt.B1, 2)))
        pz = work.C1.shape[0]
        work = work.replace(
            B1=np.hstack([work.B1, np.zeros((work.n, p2))]),
            D11=np.hstack([work.D11, np.zeros((pz, p2))]),
            D21=np.hstack([work.D21, eps * np.eye(p2)]),
        )
        regularised = True
    del s12, s21
    nz = _normalise(work)
    # re-balance after the normalisation (B2 V / s and C2 can be huge for a nearly singular
    # problem); X, Y change by congruence, the controller's transfer function does not
    nz = _Normalised(balance_states(nz.pt), nz.tu, nz.ty, nz.d_bound, nz.m1, nz.p1)
    # frequency normalisation s' = s / alpha (norm-preserving): eigenvalues of order one
    alpha = 1.0
    if nz.pt.n:
        alpha = max(float(np.max(np.abs(np.linalg.eigvals(nz.pt.A)))), 1e-300)
        ra = np.sqrt(alpha)
        q = nz.pt
        nz = _Normalised(q.replace(A=q.A / alpha, B1=q.B1 / ra, B2=q.B2 / ra, C1=q.C1 / ra,
                                   C2=q.C2 / ra), nz.tu, nz.ty, nz.d_bound, nz.m1, nz.p1)
    iters = 0

    def test(g: float):
        nonlocal iters
        iters += 1
        return _test_gamma(nz, g)

    if gamma_fixed is not None:
        sol, why = test(float(gamma_fixed))
        if sol is None:
            raise InfeasibleError(f"gamma = {gamma_fixed:.8g} not admissible ({why})")
        return _finish(sol, nz, float(gamma_fixed), None, iters, regularised, alpha)
    lo = nz.d_bound
    g = gamma_start if gamma_start is not None else max(2.0 * lo, scale)
    best = None
    reasons = []
    sol, why = test(g)
    if sol is None:
        reasons.append(why)
        lo = max(lo, g)
        for _ in range(_MAX_BRACKET):
            g *= 4.0
            sol, why = test(g)
            if sol is not None:
                break
            lo = g
        if sol is None:
            raise InfeasibleError(
                "Riccati gamma-iteration found no admissible gamma up to "
                f"{g:.3g} (last reason: {why}); check stabilisability of (A, B2) and "
                "detectability of (C2, A) with check_assumptions()"
            )
    hi, best = g, sol
    if lo == nz.d_bound:
        # search downwards for an infeasible level
        gd = hi
        for _ in range(_MAX_BRACKET):
            gd = max(gd / 4.0, lo * (1 + 1e-9)) if lo > 0 else gd / 4.0
            sol, why = test(gd)
            if sol is None:
                lo = gd
                break
            hi, best = gd, sol
            if lo > 0 and gd <= lo * (1 + 1e-9):
                break
    glow = lo if lo > 0 else None
    for _ in range(_MAX_BISECT):
        if lo > 0 and hi / lo - 1.0 <= gamma_tol:
            break
        if lo <= 0:
            break
        mid = np.sqrt(lo * hi)
        sol, why = test(mid)
        if sol is None:
            lo = mid
            glow = mid
        else:
            hi, best = mid, sol
    return _finish(best, nz, float(hi), glow, iters, regularised, alpha)


def _finish(sol, nz: _Normalised, gamma: float, glow, iters: int, regularised: bool,
            alpha: float) -> RiccatiOutcome:
    """Undo the frequency normalisation and the u/y changes of variables."""
    ek, ak, bk, ck, dk, x, y = sol
    ak = ak * alpha
    bk = bk * np.sqrt(alpha)
    ck = ck * np.sqrt(alpha)
    bk = bk @ nz.ty
    ck = nz.tu @ ck
    dk = nz.tu @ dk @ nz.ty
    return RiccatiOutcome(ek, ak, bk, ck, dk, gamma, glow, iters, regularised, x, y)
