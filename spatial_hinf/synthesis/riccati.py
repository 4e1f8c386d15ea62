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
from ._common import Partition, balance_states, controller_to, plant_copy_loop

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



# ------------------------------------------------------------ warm-started norm
class WarmNorm:
    """H-infinity norm of discrete systems met in sequence, warm-started at the last peak.

    The algorithm of :func:`~spatial_hinf.synthesis.norms.hinf_norm` (exact bilinear map,
    Bruinsma-Steinbuch level-set iteration, singular values evaluated on the discrete
    realisation) except for the initial lower bound: :func:`hinf_norm` evaluates every
    pole frequency first (about 50 frequency responses for 33 states, half its time),
    here only DC, Nyquist and the peak frequency of the previous call -- the central
    controllers of nearby gamma levels peak at nearly the same frequency. The level-set
    iteration finds every crossing of its level whatever the start, so the value is the
    norm all the same (to ``2 rtol``); the local polish of :func:`hinf_norm` is left out.
    For ranking gamma levels only: the returned controller's norm is recomputed by
    :func:`hinf_norm` and certified by the drivers.

    Parameters
    ----------
    rtol : float
        Relative accuracy, as in :func:`hinf_norm`.
    """

    def __init__(self, rtol: float = 1e-9) -> None:
        self.rtol = rtol
        self.peak: float | None = None  # bilinear frequency of the last peak

    def __call__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> float:
        """``||D + C (zI - A)^{-1} B||_inf``; ``inf`` unless ``A`` is Schur stable."""
        from ._common import bilinear_d2c
        from .norms import _MAX_ITER, _balance, _discrete_sigma, _imag_axis_freqs

        n = a.shape[0]
        if n and np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
            return np.inf
        dn = float(np.linalg.norm(d, 2)) if d.size else 0.0
        if n == 0 or b.size == 0 or c.size == 0:
            return dn
        a, b, c = _balance(a, b, c)
        sig = _discrete_sigma(a, b, c, d)
        ac, bc, cc, dc = bilinear_d2c(a, b, c, d)
        cand = [0.0]
        if self.peak is not None and np.isfinite(self.peak):
            cand.append(self.peak)
        else:
            poles = np.linalg.eigvals(ac)
            cand += list(np.abs(poles.imag[poles.imag > 0])) + list(np.abs(poles))
        best, wbest = sig(np.inf), np.inf
        for w in cand:
            v = sig(w)
            if v > best:
                best, wbest = v, w
        if best == 0.0:
            return 0.0
        for _ in range(_MAX_ITER):
            ws = np.sort(_imag_axis_freqs(ac, bc, cc, dc, (1.0 + 2.0 * self.rtol) * best))
            if ws.size == 0:
                break
            improved = False
            for wm in (ws if ws.size == 1 else 0.5 * (ws[:-1] + ws[1:])):
                v = sig(wm)
                if v > best:
                    best, wbest, improved = v, wm, True
            if not improved:
                break
        # parabolic refinement of the peak (a lower bound can only rise): within 1e-13 of
        # hinf_norm's bounded-minimiser polish on the wafer-stage loops, at 6 evaluations
        for h in (1e-3, 1e-5):
            if not (np.isfinite(wbest) and wbest > 0):
                break
            lo_, hi_ = sig(wbest * (1.0 - h)), sig(wbest * (1.0 + h))
            curv = lo_ - 2.0 * best + hi_
            if curv < 0:
                w = wbest * (1.0 + h * 0.5 * (lo_ - hi_) / curv)
                v = sig(w)
                for vv, ww in ((v, w), (lo_, wbest * (1.0 - h)), (hi_, wbest * (1.0 + h))):
                    if vv > best:
                        best, wbest = vv, ww
        self.peak = wbest
        return best * (1.0 + 2.0 * self.rtol)


# ------------------------------------------------------------ verified level search
class _Converged(Exception):
    """Raised inside the root finder once the verified bracket is narrow enough."""


def verified_level_search(evaluate, g0: float, *, gamma_tol: float, max_steps: int,
                          max_grow: int = 12, polish: tuple[float, ...] = ()):
    """Smallest verified H-infinity level by a safeguarded root search on achieved norms.

    A level ``g`` is *accepted* when the controller built at ``g`` achieves it,
    ``nrm(g) <= g (1 + 1e-9)``, with ``nrm`` its recomputed closed-loop norm (DESIGN.md
    section 7, trap 7: the algebraic Riccati tests alone can accept levels far below the
    optimum). Every controller with a finite norm, accepted or not, is a candidate, and
    ``U`` is the smallest norm seen: an upper bound on the optimum. ``lo`` is the largest
    rejected level below ``U`` (a rejection at or above ``U`` is a false one and is
    ignored); the search stops when ``U <= lo (1 + gamma_tol)``.

    The levels are not bisected blindly (a geometric bisection needs
    ``log2(log(hi / lo) / gamma_tol)`` of them, 16 for the wafer-stage plant at 1e-4):

    * bracket: from the first accepted level, the level equal to its achieved norm (above
      the optimum, hence accepted in theory), then below the fixed point ``g = nrm(g)``
      of the secant through the two lowest accepted ``(g, nrm(g))``, by its distance to
      the lowest one (the secant overestimates: ``nrm`` curves down towards the optimum);
    * when the best norm came from a *rejected* level -- below the optimum, where the
      algebraic test still passes and the controller's norm is closest to the optimum
      (wafer-stage plant: ``+0.8..8 d^2`` relative at ``(1 - d)`` times it, against
      ``+0.36 d`` at ``(1 + d)``) -- the next level is just below ``U`` after a
      rejection and below the secant's fixed point after an acceptance;
    * otherwise Brent's method (:func:`scipy.optimize.brentq`) on
      ``f(u) = log(U / (g (1 + 1e-9)))``, ``u = log g``, which is ``<= 0`` at accepted
      levels and ``> 0`` at rejected ones below ``U`` (its sign change is the optimum);
    * safeguards: a bisection of ``[lo, U]`` whenever the bracket did not halve in two
      levels, or the root finder stops without converging.

    Measured (wafer-stage tracking plant, both weights): 6 levels for ``gamma_tol =
    1e-4`` (was 16), 8-10 for 1e-7 (was 58-60 with a golden-section scan of the edge);
    on 30 seeded random discrete plants 6-27 levels, 12 on average (bisection: 13-19).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(g) -> (nrm, controller)`` or ``None`` (level rejected by the algebraic
        test, no controller). ``nrm`` is ``inf`` for a non-stabilising controller.
    g0 : float
        First level tried; multiplied by 4 (at most ``max_grow`` times) until accepted.
    gamma_tol : float
        Relative width of the final verified bracket.
    max_steps : int
        Bound on the number of evaluations.
    max_grow : int
        Bound on the upward search for a first accepted level.
    polish : tuple of float
        Relative offsets ``d``: when the best controller comes from an accepted level,
        the levels ``lo (1 - d)`` are evaluated in turn until one yields a controller
        (below the optimum the central controller can be closer to it than any accepted
        one; an accepted level there also exposes a false rejection at ``lo``, and the
        search resumes).

    Returns
    -------
    tuple or None
        ``(nrm, controller, lo, steps)`` for the best candidate (``lo`` is ``None`` if no
        level was rejected below it), or ``None`` if no level was accepted.
    """
    from scipy.optimize import brentq

    cache: dict[float, tuple[bool, float]] = {}
    levels: dict[float, float] = {}  # log level -> level (brentq's ends map back exactly)
    rejected: list[float] = []
    accepted: list[float] = []
    hist: list[float] = []
    best: list = [np.inf, None, False]  # norm, controller, from an accepted level
    steps = 0

    def run(g: float) -> bool:
        nonlocal steps
        if g in cache:
            return cache[g][0]
        steps += 1
        try:
            out = evaluate(g)
        except (np.linalg.LinAlgError, ValueError):
            out = None
        nrm = np.inf
        if out is not None and np.isfinite(out[0]):
            nrm = float(out[0])
        ok = bool(nrm <= g * (1.0 + 1e-9))
        if nrm < best[0]:
            best[:] = [nrm, out[1], ok]
        cache[g] = (ok, nrm)
        hist.append(g)
        levels[float(np.log(g))] = g
        (accepted if ok else rejected).append(g)
        return ok

    def lower() -> float | None:
        below = [g for g in rejected if g < best[0]]
        return max(below) if below else None

    def done() -> bool:
        lo = lower()
        return lo is not None and best[0] <= lo * (1.0 + gamma_tol)

    def f(u: float) -> float:
        g = levels.get(u, float(np.exp(u)))
        run(g)
        if done():
            raise _Converged
        return float(np.log(best[0] / (g * (1.0 + 1e-9))))

    def secant() -> float | None:
        """Fixed point ``g = nrm(g)`` of the line through the two lowest accepted levels."""
        if len(accepted) < 2:
            return None
        g1, g2 = sorted(accepted)[:2]
        n1, n2 = cache[g1][1], cache[g2][1]
        sl = (n2 - n1) / (g2 - g1)
        if not -0.5 <= sl <= 0.9:
            return None
        ge = (n1 - sl * g1) / (1.0 - sl)
        return ge if 0.0 < ge < g1 else None

    g = float(g0)
    for _ in range(max_grow):
        if run(g):
            break
        g *= 4.0
    if not accepted:
        return None
    polished = False
    for _ in range(4 * max_steps):  # every pass evaluates at least one new level
        # bracket: an accepted level above and a rejected one below the best norm
        fac = 0.9
        while lower() is None and steps < max_steps:
            top, ub = min(accepted), best[0]
            ge = secant()
            c = None
            if ge is not None:
                # below the fixed point of the secant, by its distance to the lowest
                # accepted level (the secant overestimates: the norm curves down)
                c = max(ge - (top - ge), 0.25 * ub)
            elif top > (1.0 + 1e-3) * ub:
                c = ub  # the best norm is above the optimum: a close accepted level
            if c is None or c in cache or c >= ub * (1.0 + 1e-3):
                # step below the best norm, by the last relative improvement squared
                # (within [0.25, fac]; fac shrinks while levels keep being accepted)
                c = ub * max(0.25, min((ub / top) ** 2, fac))
                fac = max(0.25, fac * fac)
            run(c)
        if done() or steps >= max_steps:
            if steps >= max_steps or polished or not polish or not best[2]:
                break
            polished = True
            lo = lower()
            if lo is None:
                break
            for d in polish:
                if steps >= max_steps:
                    break
                run(lo * (1.0 - d))
                if np.isfinite(cache[lo * (1.0 - d)][1]):
                    break
            continue
        lo = lower()
        if not best[2]:
            widths: list[float] = []
            while not done() and steps < max_steps and lower() is not None:
                lo, ub = lower(), best[0]
                widths.append(float(np.log(ub / lo)))
                ok_last, n_last = cache[hist[-1]]
                ge = secant()
                if len(widths) >= 3 and widths[-1] > 0.5 * widths[-3]:
                    c = float(np.sqrt(lo * ub))  # slow progress: bisect
                elif ok_last and ge is not None:
                    # accepted: below the secant's fixed point by its distance to the
                    # lowest accepted level (the secant overestimates, the norm curving)
                    c = ge - (min(accepted) - ge)
                    if c <= lo:
                        c = lo * (ub / lo) ** 0.25
                elif not ok_last and n_last == ub:
                    # rejected, but its controller has the best norm (below the optimum,
                    # where the algebraic test still passes): the optimum is just below U
                    c = ub / (1.0 + 0.25 * gamma_tol)
                elif not ok_last and ge is not None and lo < ge < ub:
                    c = ge * (1.0 + 0.25 * gamma_tol)  # rejected: just above the estimate
                else:
                    c = float(np.sqrt(lo * ub))
                if not lo * (1.0 + 0.125 * gamma_tol) < c < ub or c in cache:
                    c = float(np.sqrt(lo * ub))
                run(c)
            continue
        try:
            brentq(f, float(np.log(lo)), float(np.log(min(accepted))),
                   xtol=0.25 * float(np.log1p(gamma_tol)), rtol=4.0 * np.finfo(float).eps,
                   maxiter=max(1, max_steps - steps), full_output=True, disp=False)
        except _Converged:
            continue
        except ValueError:  # no sign change left (stale values): bisect instead
            pass
        # safeguard: bisection of [lo, U] (each step halves it in log scale)
        while not done() and steps < max_steps and lower() is not None:
            run(float(np.sqrt(lower() * best[0])))
    if best[1] is None:
        return None
    return best[0], best[1], lower(), steps


# ------------------------------------------------------------------ discrete time
@dataclass(frozen=True)
class DiscreteOutcome:
    """Result of :func:`riccati_discrete`: a verified discrete controller (``u = K y``)."""

    ak: np.ndarray
    bk: np.ndarray
    ck: np.ndarray
    dk: np.ndarray
    gamma: float  # recomputed closed-loop norm of this controller
    gamma_lower: float | None  # largest level rejected below gamma (not a certified bound)
    iterations: int


def _fi_gains(a, b1, b2, c1, d11, d12, g: float, balance: bool = True):
    """Discrete full-information test at level ``g`` (Green & Limebeer 1995, ch. 11).

    Stabilising ``X >= 0`` of ``X = A'XA + C1'C1 - (A'XB + C1'D)(R + B'XB)^{-1}(..)'``,
    ``B = [B1 B2]``, ``D = [D11 D12]``, ``R = D'D - diag(g^2 I, 0)``, with ``H_uu > 0`` and
    ``H_ww - H_wu H_uu^{-1} H_uw < 0`` (``H = R + B'XB``). Returns ``(X, H, F)`` with the
    joint worst-case/optimal gain ``[w; u] = F x`` or ``None``.

    With ``balance`` (default) the Riccati equation is solved, and ``X`` tested for
    definiteness, for whitened controls (``u = Tu u'``, ``D12 Tu`` orthonormal columns,
    when ``D12`` has full column rank) in the state scaling of
    :func:`spatial_hinf.feedforward._balance_system` (SLICOT TB01ID on
    ``[[A, B], [C1, 0]]``); ``X``, ``H`` and ``F`` are returned for the caller's
    coordinates. Without it the wafer-stage tracking plant in the driver's coordinates
    (``sigma(D12) ~ 1e-9``, ``||B|| ~ 2.7e3``) gave ``X`` eigenvalues of ``-8e-5`` (of
    ``||X|| = 14``) at 1.01 and 3 times the optimum, and a unit-circle pencil at 1.001
    times it: rejected levels above the optimum. Callers that prepared the plant so pass
    ``balance=False``.
    """
    from ..feedforward import _balance_system, _dare  # TB01ID scaling; robust ordered-QZ DARE

    m1 = b1.shape[1]
    if balance and a.shape[0]:
        m2 = b2.shape[1]
        tu = np.eye(m2)
        if m2:
            _, s12, v12t = np.linalg.svd(d12, full_matrices=False)
            if s12.size == m2 and s12[-1] > 1e-14 * max(s12[0], 1e-300):
                tu = v12t.T / s12
        b2w, d12w = b2 @ tu, d12 @ tu
        sc = _balance_system(a, np.hstack([b1, b2w]), c1)
        sol = _fi_gains(a * sc[None, :] / sc[:, None], b1 / sc[:, None], b2w / sc[:, None],
                        c1 * sc[None, :], d11, d12w, g, balance=False)
        if sol is None:
            return None
        x, h, f = sol
        # x = diag(sc) x~, u = Tu u': X = diag(sc)^-1 X~ diag(sc)^-1, F = T F~ diag(sc)^-1,
        # H = T^-T H~ T^-1 with T = diag(I, Tu)
        t = sla.block_diag(np.eye(m1), tu)
        ti = np.linalg.inv(t)
        return (x / sc[:, None] / sc[None, :], ti.T @ h @ ti, t @ (f / sc[None, :]))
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
    fi = _fi_gains(a, b1, b2, c1, d11, d12, g, balance=False)  # riccati_discrete balances pt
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
        fc = _fi_gains(ao.T, cr.T, cy.T, bs.T, drs.T, dys.T, 1.0, balance=False)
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
    far below it (DESIGN trap 7). The levels are chosen by
    :func:`verified_level_search` (a safeguarded root search on the achieved norms, a few
    levels instead of a bisection's ~16), bounded by ``max_steps``.

    The states are scaled like SLICOT TB01ID (:func:`spatial_hinf.feedforward.
    _balance_system`, ``[[A, B], [C, 0]]`` with ``B = [B1 B2]``, ``C = [C1; C2]``) after
    ``u`` and ``y`` are whitened. :func:`balance_states` balances the bordered matrix as a
    whole and left ``||B|| ~ 2.7e3`` on the wafer-stage tracking plant, where the FI
    Riccati solution then carried ``-8e-5`` eigenvalues (of ``||X|| = 14``) at 1.01 and 3
    times the optimum: false rejections above the optimum, which can end a search there.

    In the disturbance-feedforward case (the closed-form gains of :func:`_df_gains`) the
    controller is a copy of the plant driven by ``w = D21^{-1} (y - C2 x^)``; the
    estimation error ``x - x^`` is then uncontrollable from ``w``, with the stable
    dynamics ``A - B1 D21^{-1} C2``, and the closed-loop norm is computed exactly on the
    ``n``-state reduction (after checking the copy structure on the matrices, to
    rounding); otherwise on the ``2 n``-state closed loop. The levels are ranked with
    :class:`WarmNorm`; the returned controller's norm is recomputed by
    :func:`~spatial_hinf.synthesis.norms.hinf_norm` (and certified by the driver).

    Parameters
    ----------
    pt : Partition
        Discrete plant with ``D22 = 0``.
    gamma_tol : float
        Relative width of the final verified bracket ``[gamma_lower, gamma]``.
    max_steps : int
        Bound on the number of gamma levels.

    Returns
    -------
    DiscreteOutcome
        Controller in the coordinates of ``pt`` (``u = K y``) with its recomputed norm.

    Raises
    ------
    InfeasibleError
        If no level is verified within the bounded search.
    """
    from ..feedforward import _balance_system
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
    pt, tx = balance_states(pt.replace(B2=pt.B2 @ tu, D12=pt.D12 @ tu, C2=ty @ pt.C2,
                                       D21=ty @ pt.D21), with_scaling=True)
    if n:
        sc = _balance_system(pt.A, np.hstack([pt.B1, pt.B2]), np.vstack([pt.C1, pt.C2]))
        tx = tx * sc  # x_caller = diag(tx) x_internal
        pt = pt.replace(A=pt.A * sc[None, :] / sc[:, None], B1=pt.B1 / sc[:, None],
                        B2=pt.B2 / sc[:, None], C1=pt.C1 * sc[None, :],
                        C2=pt.C2 * sc[None, :])
    a, b1, b2, c1, c2 = pt.A, pt.B1, pt.B2, pt.C1, pt.C2
    d11, d12, d21 = pt.D11, pt.D12, pt.D21
    # disturbance feedforward: the controller's error dynamics A - B1 D21^{-1} C2 (stable)
    df = None
    if n and p2 == m1 and np.linalg.cond(d21) <= 1e8:
        bf = np.linalg.solve(d21.T, b1.T).T  # B1 D21^{-1}
        af = a - bf @ c2
        if np.max(np.abs(np.linalg.eigvals(af))) < 1.0:
            df = (af, bf)

    def loop(k):
        """Closed loop of ``k``: the exact ``n``-state DF reduction if it applies."""
        ak, bk, ck, dk = k
        red = None if df is None else plant_copy_loop(pt, *df, ak, bk, ck, dk)
        if red is not None:
            return red
        return (np.block([[a + b2 @ dk @ c2, b2 @ ck], [bk @ c2, ak]]),
                np.vstack([b1 + b2 @ dk @ d21, bk @ d21]),
                np.hstack([c1 + d12 @ dk @ c2, d12 @ ck]), d11 + d12 @ dk @ d21)

    warm = WarmNorm()

    def evaluate(g: float):
        k = _discrete_controller(pt, g)
        if k is None or not all(np.all(np.isfinite(m)) for m in k):
            return None
        return warm(*loop(k)), k

    scale = max(
        1e-300,
        float(np.linalg.norm(np.hstack([c1, d11, d12]), 2)),
        float(np.linalg.norm(np.vstack([b1, d11, d21]), 2)),
    )
    res = verified_level_search(evaluate, scale, gamma_tol=gamma_tol, max_steps=max_steps)
    if res is None:
        raise InfeasibleError(
            f"discrete Riccati iteration verified no gamma level up to {scale * 4.0 ** 11:.3g}")
    _, best, lo, steps = res
    # the returned controller's norm recomputed by hinf_norm (WarmNorm only ranked levels)
    nrm = hinf_norm(make_ss(*loop(best), pt.dt))
    if not np.isfinite(nrm):
        raise InfeasibleError("discrete Riccati iteration: best controller not stabilising")
    # in the caller's state coordinates (a DF plant-copy controller stays a copy there)
    ak, bk, ck, dk = controller_to(*best, tx)
    lo = float(lo) if lo is not None else None
    return DiscreteOutcome(ak, bk @ ty, tu @ ck, tu @ dk @ ty, float(nrm), lo, steps)
