"""Riccati level tests at a normalised plant: continuous Glover-Doyle, discrete FI/FC.

Each test answers one question -- is the level ``g`` admissible, and if so, what is the
central controller? -- for a plant the caller has reduced (:mod:`.reductions`):
``D22 = 0``, states balanced, and for the continuous test ``D12 = [0; I]``,
``D21 = [0 I]`` (:class:`~.reductions.NormaliseD`). The gamma search around them and the
certificate of every controller are :mod:`.search` and :mod:`.certificate`.

Continuous time (:func:`continuous_level`): Zhou, Doyle & Glover, *Robust and Optimal
Control* (1996), Theorem 17.1 (general ``D11``). The two Riccati equations are solved
from their *extended* Hamiltonian pencils (no ``R^{-1}`` formed, with balancing; Arnold
& Laub 1984, via :func:`scipy.linalg.solve_continuous_are`): forming the Hamiltonian
``H - B R^{-1} S'`` explicitly mixes the scales of a weight pole near ``s = 0`` with those
of the plant, which sorts eigenvalues near the imaginary axis to the wrong side.

Discrete time (:func:`discrete_controller`): the full-information Riccati equation, then
the full-control one of the output-estimation problem (Green & Limebeer 1995, ch. 11).

References
----------
K. Glover and J. C. Doyle, Systems & Control Letters 11 (1988) 167-172.
K. Zhou, J. C. Doyle and K. Glover, *Robust and Optimal Control*, Prentice Hall 1996.
M. Green and D. J. N. Limebeer, *Linear Robust Control*, Prentice Hall 1995.
W. F. Arnold and A. J. Laub, Proc. IEEE 72 (1984) 1746-1754.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..lti import Partition

__all__ = ["continuous_level", "discrete_controller", "fi_gains", "fi_solution", "dare", "psd",
           "rank_deficient"]


def psd(x: np.ndarray, scale: float, rtol: float) -> bool:
    """``x`` positive semidefinite to rounding: ``min eig >= -rtol max(||x||, scale)``.

    ``scale`` is the natural size of the equation's solution (``||Q|| / ||A||``): a
    solution that is zero in exact arithmetic (e.g. ``Y = 0`` when the measurement sees
    every disturbance) is rounding noise of both signs, which a test relative to its own
    norm would reject.
    """
    if x.size == 0:
        return True
    ev = np.linalg.eigvalsh(0.5 * (x + x.T))
    return bool(np.all(np.isfinite(ev)) and ev[0] >= -rtol * max(float(np.abs(ev).max()),
                                                                  scale, 1e-300))


def _zero_solution(a: np.ndarray, b2: np.ndarray, c1: np.ndarray, d12: np.ndarray) -> bool:
    """Whether ``X = 0`` is the stabilising solution of the X equation exactly.

    Full control (dually, for ``Y``: disturbance feedforward, Zhou et al. 1996 Sec. 16.7):
    ``D12`` square and invertible makes ``D~ R^{-1} D~' = I``, so ``X = 0`` solves the
    equation, and it is the stabilising solution exactly when ``A - B2 D12^{-1} C1`` is
    stable. A numerical solver would return rounding noise of both signs instead, with an
    error growing as that matrix's slowest pole (e.g. an integral-action weight's) nears
    the imaginary axis, where the pencil's stable and unstable eigenvalues meet.
    """
    if d12.shape[0] != d12.shape[1] or d12.size == 0 or np.linalg.cond(d12) > 1e8:
        return False
    if a.size == 0:
        return True
    ev = np.linalg.eigvals(a - b2 @ np.linalg.solve(d12, c1))
    return bool(np.max(ev.real) < -1e-12 * max(float(np.linalg.norm(a, 2)), 1e-300))


def fi_solution(pt: Partition, g: float) -> np.ndarray | None:
    """Stabilising solution ``X`` of the continuous full-information Riccati equation at
    level ``g`` (ZDG Thm 17.1's X equation, any ``D12`` of full column rank), or ``None``."""
    m1 = pt.B1.shape[1]
    d1d = np.hstack([pt.D11, pt.D12])
    r = d1d.T @ d1d
    r[:m1, :m1] -= g * g * np.eye(m1)
    try:
        x = sla.solve_continuous_are(pt.A, np.hstack([pt.B1, pt.B2]), pt.C1.T @ pt.C1, r,
                                     s=pt.C1.T @ d1d)
    except (np.linalg.LinAlgError, ValueError):
        return None
    return x if np.all(np.isfinite(x)) else None


def continuous_level(pt: Partition, g: float, d_bound: float, psd_rtol: float):
    """Admissibility of ``g`` and the central controller (ZDG Thm 17.1 (i)-(iv)).

    Parameters
    ----------
    pt : Partition
        Continuous plant with ``D22 = 0``, ``D12 = [0; I]``, ``D21 = [0 I]``.
    g : float
        Level.
    d_bound : float
        Condition (i): no level at or below it is admissible.
    psd_rtol : float
        Relative tolerance of the semidefiniteness tests (:func:`psd`).

    Returns
    -------
    controller : tuple of numpy.ndarray or None
        ``(A_K, B_K, C_K, D_K)`` of the central controller.
    reason : str
        Why the level was rejected (empty if admissible).
    decisive : bool
        True when an algebraic condition failed (the level is below the optimum); False
        when the conditions held but the central controller does not stabilise (numerical).
    """
    m1, m2, p1, p2 = pt.dims
    n = pt.n
    if g <= d_bound * (1 + 1e-12):
        return None, "gamma below the D11 bound", True
    a, b1, b2, c1, c2 = pt.A, pt.B1, pt.B2, pt.C1, pt.C2
    d11, d21 = pt.D11, pt.D21
    g2 = g * g
    b = np.hstack([b1, b2])
    c = np.vstack([c1, c2])
    d1d = np.hstack([d11, pt.D12])
    dd1 = np.vstack([d11, d21])
    r = d1d.T @ d1d
    r[:m1, :m1] -= g2 * np.eye(m1)
    rt = dd1 @ dd1.T
    rt[:p1, :p1] -= g2 * np.eye(p1)
    an = max(float(np.linalg.norm(a, 2)), 1e-300)
    sols = []
    for name, args, exact_zero in (
            ("X", (a, b, c1.T @ c1, r, c1.T @ d1d), _zero_solution(a, b2, c1, pt.D12)),
            ("Y", (a.T, c.T, b1 @ b1.T, rt, b1 @ dd1.T), _zero_solution(a.T, c2.T, b1.T, d21.T))):
        if exact_zero:
            sols.append(np.zeros((n, n)))
            continue
        try:
            x = sla.solve_continuous_are(*args[:4], s=args[4]) if n else np.zeros((0, 0))
        except (np.linalg.LinAlgError, ValueError) as exc:
            return None, f"{name}: {exc}", True
        if not np.all(np.isfinite(x)):
            return None, f"{name}: not finite", True
        x = 0.5 * (x + x.T)
        if not psd(x, float(np.linalg.norm(args[2], 2)) / an, psd_rtol):
            return None, f"{name} not positive semidefinite", True
        sols.append(x)
    x, y = sols
    rho = float(np.max(np.abs(np.linalg.eigvals(x @ y)))) if n else 0.0
    if rho >= g2 * (1 - 1e-12):
        return None, "rho(XY) >= gamma^2", True
    return _central_controller(pt, g, x, y, r, rt)


def _central_controller(pt: Partition, g: float, x: np.ndarray, y: np.ndarray,
                        r: np.ndarray, rt: np.ndarray):
    """The central controller of ZDG Thm 17.1 at an admissible level (``F``, ``L`` and the
    ``D^`` blocks; normalised plant), as :func:`continuous_level` returns it."""
    m1, m2, p1, p2 = pt.dims
    n = pt.n
    a, b1, b2, c1, c2 = pt.A, pt.B1, pt.B2, pt.C1, pt.C2
    d11 = pt.D11
    g2 = g * g
    b = np.hstack([b1, b2])
    c = np.vstack([c1, c2])
    d1d = np.hstack([d11, pt.D12])
    dd1 = np.vstack([d11, pt.D21])
    f = -np.linalg.solve(r, d1d.T @ c1 + b.T @ x)
    lg = -np.linalg.solve(rt, dd1 @ b1.T + c @ y).T
    a1, b1n = p1 - m2, m1 - p2
    f2, f12 = f[m1:, :], f[b1n:m1, :]
    l2, l12 = lg[:, p1:], lg[:, a1:p1]
    d1111, d1112 = d11[:a1, :b1n], d11[:a1, b1n:]
    d1121, d1122 = d11[a1:, :b1n], d11[a1:, b1n:]
    ga = g2 * np.eye(a1) - d1111 @ d1111.T
    gb = g2 * np.eye(b1n) - d1111.T @ d1111
    dh11 = -d1121 @ d1111.T @ np.linalg.solve(ga, d1112) - d1122 if a1 else -d1122
    m12 = np.eye(m2) - (d1121 @ np.linalg.solve(gb, d1121.T) if b1n else 0.0)
    m21 = np.eye(p2) - (d1112.T @ np.linalg.solve(ga, d1112) if a1 else 0.0)
    try:
        dh12 = np.linalg.cholesky(0.5 * (m12 + m12.T))
        dh21 = np.linalg.cholesky(0.5 * (m21 + m21.T)).T
    except np.linalg.LinAlgError:
        return None, "D^12 or D^21 not positive", True
    # E = I - Y X / g^2 is invertible since rho(XY) < g^2; the controller in descriptor
    # form E xk' = A^ xk + B^ y is brought to standard form by one solve with E
    e = np.eye(n) - (y @ x) / g2
    bt2 = (b2 + l12) @ dh12
    ch2 = -dh21 @ (c2 + f12)
    bt1 = -l2 + bt2 @ np.linalg.solve(dh12, dh11)
    ch1 = f2 + dh11 @ np.linalg.solve(dh21, ch2)
    at = e @ (a + b @ f) + bt1 @ np.linalg.solve(dh21, ch2)
    try:
        ak, bk = np.linalg.solve(e, at), np.linalg.solve(e, bt1)
    except np.linalg.LinAlgError:
        return None, "I - YX/gamma^2 singular", False
    return (ak, bk, ch1, dh11), "", False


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


def fi_gains(a, b1, b2, c1, d11, d12, g: float):
    """Discrete full-information test at level ``g`` (Green & Limebeer 1995, ch. 11).

    Stabilising ``X >= 0`` of ``X = A'XA + C1'C1 - (A'XB + C1'D)(R + B'XB)^{-1}(..)'``,
    ``B = [B1 B2]``, ``D = [D11 D12]``, ``R = D'D - diag(g^2 I, 0)``, with ``H_uu > 0`` and
    ``H_ww - H_wu H_uu^{-1} H_uw < 0`` (``H = R + B'XB``). Returns ``(X, H, F)`` with the
    joint worst-case/optimal gain ``[w; u] = F x`` or ``None``.

    The caller whitens ``u`` and balances the states first (:class:`~.reductions.Whiten`,
    :class:`~.reductions.Balance`): the definiteness test of ``X`` is relative.
    """
    m1 = b1.shape[1]
    bb = np.hstack([b1, b2])
    db = np.hstack([d11, d12])
    r = db.T @ db
    r[:m1, :m1] -= g * g * np.eye(m1)
    q = c1.T @ c1
    s = c1.T @ db
    try:
        x = dare(a, bb, q, r, s)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(x)):
        return None
    # X ~ 0 is legitimate (e.g. a trivial filter when y = w): judge definiteness against
    # the open-loop cost scale ||Q|| / (1 - rho(A)) too
    rho = float(np.max(np.abs(np.linalg.eigvals(a)))) if a.size else 0.0
    if not psd(x, 1e-6 * float(np.linalg.norm(q, 2)) / max(1.0 - rho, 1e-12), 1e-6):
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
    (Schur). The full-control problem of :func:`discrete_controller` is the transpose of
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


def discrete_controller(pt: Partition, g: float):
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
    from an indefinite solution.
    """
    m1, m2, p1, p2 = pt.dims
    a, b1, b2, c1, c2 = pt.A, pt.B1, pt.B2, pt.C1, pt.C2
    d11, d12, d21 = pt.D11, pt.D12, pt.D21
    fi = fi_gains(a, b1, b2, c1, d11, d12, g)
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
        fc = fi_gains(ao.T, cr.T, cy.T, bs.T, drs.T, dys.T, 1.0)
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


def dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
          S: np.ndarray) -> np.ndarray:
    """Stabilising solution of the discrete ARE with indefinite ``R``.

    ``X = A'XA - (A'XB + S)(R + B'XB)^{-1}(B'XA + S') + Q`` from the deflating
    subspace of the extended symplectic pencil (Van Dooren 1981), ordered by QZ.
    Unlike :func:`scipy.linalg.solve_discrete_are` it accepts stable eigenvalues
    close to the unit circle -- the lightly damped transmission zeros of a
    square collocated plant put them there; genuine unit-circle eigenvalues
    still raise.
    """
    n, m = B.shape
    H = np.block([[A, np.zeros((n, n)), B], [-Q, np.eye(n), -S], [S.T, np.zeros((m, n)), R]])
    J = np.block([[np.eye(n), np.zeros((n, n + m))],
                  [np.zeros((n, n)), A.T, np.zeros((n, m))],
                  [np.zeros((m, n)), -B.T, np.zeros((m, m))]])
    q, _ = np.linalg.qr(H[:, -m:], mode="complete")
    H = q[:, m:].T @ H[:, :2 * n]
    J = q[:, m:].T @ J[:, :2 * n]
    try:
        _, _, alpha, beta, _, Z = sla.ordqz(H, J, sort="iuc", output="real")
    except ValueError:
        # the real reordering can fail to swap nearly equal 2x2 blocks; the complex
        # Schur form swaps 1x1 blocks, which always succeeds in practice
        _, _, alpha, beta, _, Z = sla.ordqz(H, J, sort="iuc", output="complex")
    lam = np.abs(alpha) / np.maximum(np.abs(beta), 1e-300)
    # Exactly n eigenvalues must lie inside the unit circle. Eigenvalues very close to
    # it are not rejected here: the caller verifies every controller it builds, which
    # is the reliable test near the optimum (docs "How hinfsyn works", trap 7).
    if int(np.sum(lam < 1.0)) != n:
        raise np.linalg.LinAlgError("symplectic pencil has eigenvalues on the unit circle")
    U11, U21 = Z[:n, :n], Z[n:, :n]
    X = np.linalg.solve(U11.T, U21.T).T
    if np.iscomplexobj(X):
        X = X.real
    return 0.5 * (X + X.T)


