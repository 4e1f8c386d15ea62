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

__all__ = ["riccati_continuous", "riccati_discrete", "RiccatiOutcome", "DiscreteOutcome",
           "rank_deficient"]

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


# ------------------------------------------------------------------ discrete time
@dataclass(frozen=True)
class DiscreteOutcome:
    """Result of :func:`riccati_discrete`: a verified discrete controller (``u = K y``)."""

    ak: np.ndarray
    bk: np.ndarray
    ck: np.ndarray
    dk: np.ndarray
    gamma: float  # recomputed closed-loop norm of this controller
    gamma_lower: float | None  # largest level rejected (not a certified bound)
    iterations: int


def _fi_gains(a, b1, b2, c1, d11, d12, g: float):
    """Discrete full-information test at level ``g`` (Green & Limebeer 1995, ch. 11).

    Stabilising ``X >= 0`` of ``X = A'XA + C1'C1 - (A'XB + C1'D)(R + B'XB)^{-1}(..)'``,
    ``B = [B1 B2]``, ``D = [D11 D12]``, ``R = D'D - diag(g^2 I, 0)``, with ``H_uu > 0`` and
    ``H_ww - H_wu H_uu^{-1} H_uw < 0`` (``H = R + B'XB``). Returns ``(X, H, F)`` with the
    joint worst-case/optimal gain ``[w; u] = F x`` or ``None``.
    """
    from ..feedforward import _dare  # robust ordered-QZ DARE (complex-Schur fallback)

    m1 = b1.shape[1]
    bb = np.hstack([b1, b2])
    db = np.hstack([d11, d12])
    r = db.T @ db
    r[:m1, :m1] -= g * g * np.eye(m1)
    q = c1.T @ c1
    s = c1.T @ db
    try:
        x = _dare(a, bb, q, r, s)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(x)):
        return None
    ev = np.linalg.eigvalsh(x)
    # X ~ 0 is legitimate (e.g. a trivial filter when y = w): judge definiteness against
    # the cost scale too; the caller verifies every controller anyway
    rho = float(np.max(np.abs(np.linalg.eigvals(a)))) if a.size else 0.0
    xs = 1e-6 * float(np.linalg.norm(q, 2)) / max(1.0 - rho, 1e-12)
    if ev.size and ev.min() < -1e-6 * max(float(np.abs(ev).max()), xs, 1e-300):
        return None
    h = r + bb.T @ x @ bb
    h = 0.5 * (h + h.T)
    huu, huw = h[m1:, m1:], h[m1:, :m1]
    try:
        if np.linalg.eigvalsh(huu).min() <= 0:
            return None
        if np.linalg.eigvalsh(h[:m1, :m1] - huw.T @ np.linalg.solve(huu, huw)).max() >= 0:
            return None
        f = -np.linalg.solve(h, bb.T @ x @ a + s.T)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(f)):
        return None
    return x, h, f


def _sqrtm_pd(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lam, v = np.linalg.eigh(0.5 * (m + m.T))
    lam = np.maximum(lam, 1e-300)
    return (v * np.sqrt(lam)) @ v.T, (v / np.sqrt(lam)) @ v.T


def _df_gains(a, b1, c2, d21, bs, drs, dys, max_cond: float = 1e8):
    """Exact full-control gains ``(L, M)`` in the disturbance-feedforward case, or ``None``.

    Applies when ``D21`` is square and invertible and ``A - B1 D21^{-1} C2`` is stable
    (Schur). The full-control problem of :func:`_discrete_controller` is the transpose of
    an FI problem with ``D12~ = Dys'`` square and invertible, for which
    ``D~ R^{-1} D~' = I`` (``D~ = [Drs' Dys']``, ``R = D~'D~ - diag(I, 0)``): ``X = 0``
    solves its DARE exactly, with ``H = R`` (``H_uu = Dys Dys' > 0``, Schur complement
    ``-I < 0``) and closed loop ``(A - B1 D21^{-1} C2)'``, so it is the stabilising
    solution exactly when that matrix is stable. The gains are then
    ``L = -Bs Dys^{-1}``, ``M = -Drs Dys^{-1}``: the controller runs a copy of the plant
    driven by ``w = D21^{-1} (y - C2 x^)`` (Zhou, Doyle & Glover 1996, Ch. 16,
    disturbance feedforward; Green & Limebeer 1995, Sec. 11.4).

    Parameters
    ----------
    a, b1, c2, d21 : numpy.ndarray
        Plant blocks (``D22 = 0``).
    bs, drs, dys : numpy.ndarray
        Blocks of the output-estimation problem (``B1 nabla^{-1/2}``,
        ``H_uu^{-1/2} H_uw nabla^{-1/2}``, ``D21 nabla^{-1/2}``).
    max_cond : float
        Largest condition number of ``D21`` treated as invertible.

    Returns
    -------
    tuple of numpy.ndarray or None
        ``(L, M)`` (``n x p2``, ``m2 x p2``), or ``None`` outside the DF case.
    """
    p2, m1 = d21.shape
    if p2 != m1 or p2 == 0 or np.linalg.cond(d21) > max_cond:
        return None
    af = a - b1 @ np.linalg.solve(d21, c2)
    if af.size and np.max(np.abs(np.linalg.eigvals(af))) >= 1.0:
        return None
    # L = -Bs Dys^{-1}, M = -Drs Dys^{-1} via the transposed solves
    lgain = -np.linalg.solve(dys.T, bs.T).T
    mgain = -np.linalg.solve(dys.T, drs.T).T
    if not (np.all(np.isfinite(lgain)) and np.all(np.isfinite(mgain))):
        return None
    return lgain, mgain


def _discrete_controller(pt: Partition, g: float):
    """Central discrete output-feedback controller at level ``g`` (``D22 = 0``) or ``None``.

    FI Riccati ``X`` first; completing the square turns ``||z||^2 - g^2 ||w||^2`` into
    ``||r||^2 - ||s||^2`` of an output-estimation problem (``u`` enters ``r`` through the
    invertible ``H_uu^{1/2}``, ``A + B F`` stable). That problem at level one is solved
    as the transpose of a second FI problem (full control), and its observer-based
    controller is the answer (Green & Limebeer 1995, Sec. 11.4-11.5; the second Riccati
    replaces ``Y`` plus the coupling condition).

    Disturbance feedforward (``D21`` square and invertible, ``A - B1 D21^{-1} C2``
    stable; e.g. ``y = w``): the full-control Riccati solution is exactly zero and its
    gains are closed-form (:func:`_df_gains`). Solving that DARE numerically returns
    rounding noise of both signs around zero, which the definiteness test cannot tell
    from an indefinite solution (measured on the paper-weight feedforward plant: every
    level rejected).
    """
    m1, m2, p1, p2 = pt.dims
    a, b1, b2, c1, c2 = pt.A, pt.B1, pt.B2, pt.C1, pt.C2
    d11, d12, d21 = pt.D11, pt.D12, pt.D21
    fi = _fi_gains(a, b1, b2, c1, d11, d12, g)
    if fi is None:
        return None
    _, h, f = fi
    fw, fu = f[:m1], f[m1:]
    huu, huw = h[m1:, m1:], h[m1:, :m1]
    nab = h[:m1, :m1] - huw.T @ np.linalg.solve(huu, huw)
    _, nh = _sqrtm_pd(-nab)  # (-nabla)^{-1/2}
    hs, hsi = _sqrtm_pd(huu)
    # output-estimation plant: s -> r, control u, measurement y
    ao = a + b1 @ fw
    bs = b1 @ nh
    cr = -hs @ fu
    drs = hsi @ huw @ nh
    cy = c2 + d21 @ fw
    dys = d21 @ nh
    df = _df_gains(a, b1, c2, d21, bs, drs, dys)
    if df is not None:
        lgain, mgain = df
    else:
        # full-control problem = transpose of a full-information problem at level one
        fc = _fi_gains(ao.T, cr.T, cy.T, bs.T, drs.T, dys.T, 1.0)
        if fc is None:
            return None
        # transposed FI: "w" has m2 entries (rows of Cr), "u" has p2 (rows of Cy); its
        # optimal u_fi = Kx x + Kw w (Kx = F_u + H_uu^{-1} H_uw F_w, Kw = -H_uu^{-1} H_uw)
        # transposes to the full-control gains L = Kx', M = Kw'
        hfc, ffc = fc[1], fc[2]
        huu2, huw2 = hfc[m2:, m2:], hfc[m2:, :m2]
        kx = ffc[m2:] + np.linalg.solve(huu2, huw2) @ ffc[:m2]
        kw = -np.linalg.solve(huu2, huw2)
        lgain, mgain = kx.T, kw.T  # n x p2, m2 x p2
    dk = hsi @ mgain
    ck = -hsi @ (cr + mgain @ cy)
    ak = ao + lgain @ cy + b2 @ ck
    bk = -lgain + b2 @ dk
    return ak, bk, ck, dk


def riccati_discrete(pt: Partition, *, gamma_tol: float = 1e-4,
                     max_steps: int = 60) -> DiscreteOutcome:
    """Discrete two-Riccati gamma-iteration with verified levels (``D22 = 0``).

    For discrete plants whose ``D12`` has full column rank and ``D21`` full row rank
    (regular in discrete time), no bilinear map and no regularisation. A level counts as
    feasible only when its central controller verifiably achieves it (closed loop stable,
    recomputed ``hinf_norm`` <= level): near the optimum the algebraic tests accept levels
    far below it (DESIGN trap 7). Geometric bisection, bounded steps; every verified
    controller tightens the upper end to its achieved norm.

    Raises
    ------
    InfeasibleError
        If no level is verified within the bounded search.
    """
    from ._common import make_ss
    from .norms import hinf_norm

    m1, m2, p1, p2 = pt.dims
    n = pt.n
    # whiten u and y (D12 Tu orthonormal columns, Ty D21 orthonormal rows; the
    # bilinear-mapped-back sizes of this problem were ~1e-9), then re-balance the states
    _, s12, v12t = np.linalg.svd(pt.D12, full_matrices=False)
    u21, s21, _ = np.linalg.svd(pt.D21, full_matrices=False)
    if s12.size < m2 or s12[-1] <= 1e-14 * max(s12[0], 1e-300) or s21.size < p2 or \
            s21[-1] <= 1e-14 * max(s21[0], 1e-300):
        raise InfeasibleError("discrete D12/D21 rank deficient")
    tu = v12t.T / s12
    ty = (u21 / s21).T
    pt = balance_states(pt.replace(B2=pt.B2 @ tu, D12=pt.D12 @ tu, C2=ty @ pt.C2,
                                   D21=ty @ pt.D21))
    cands: list[tuple[float, tuple]] = []
    steps = 0

    def achieved(k) -> float:
        ak, bk, ck, dk = k
        acl = np.block([[pt.A + pt.B2 @ dk @ pt.C2, pt.B2 @ ck], [bk @ pt.C2, ak]])
        if n and np.max(np.abs(np.linalg.eigvals(acl))) >= 1.0:
            return np.inf
        bcl = np.vstack([pt.B1 + pt.B2 @ dk @ pt.D21, bk @ pt.D21])
        ccl = np.hstack([pt.C1 + pt.D12 @ dk @ pt.C2, pt.D12 @ ck])
        dcl = pt.D11 + pt.D12 @ dk @ pt.D21
        return hinf_norm(make_ss(acl, bcl, ccl, dcl, pt.dt))

    def feasible(g: float) -> bool:
        nonlocal steps
        steps += 1
        try:
            k = _discrete_controller(pt, g)
        except (np.linalg.LinAlgError, ValueError):
            k = None
        if k is None or not all(np.all(np.isfinite(m)) for m in k):
            return False
        nrm = achieved(k)
        if not np.isfinite(nrm):
            return False
        cands.append((nrm, k))
        return nrm <= g * (1.0 + 1e-9)

    scale = max(
        1e-300,
        float(np.linalg.norm(np.hstack([pt.C1, pt.D11, pt.D12]), 2)),
        float(np.linalg.norm(np.vstack([pt.B1, pt.D11, pt.D21]), 2)),
    )
    hi = max(scale, 1e-300)
    for _ in range(12):
        if feasible(hi):
            break
        hi *= 4.0
    if not cands:
        raise InfeasibleError(
            f"discrete Riccati iteration verified no gamma level up to {hi:.3g}")
    hi = min(hi, min(c[0] for c in cands))
    # downward bracket: levels quartered until one is rejected
    lo = None
    g = hi
    for _ in range(30):
        g /= 4.0
        if feasible(g):
            hi = min(g, min(c[0] for c in cands))
        else:
            lo = g
            break
    if lo is None:
        lo = g
    while hi / lo > 1.0 + gamma_tol and steps < max_steps:
        g = np.sqrt(lo * hi)
        if feasible(g):
            hi = min(g, min(c[0] for c in cands))
        else:
            lo = g
    nrm, best = min(cands, key=lambda t: t[0])
    ak, bk, ck, dk = best
    return DiscreteOutcome(ak, bk @ ty, tu @ ck, tu @ dk @ ty, float(nrm), float(lo), steps)
