"""``hinfsyn``: one entry point for LMI and Riccati synthesis, with certification.

Pipeline (both methods):

1. validate ``P``, ``nmeas``, ``ncon`` and the options;
2. discrete plants: exact bilinear map ``s = (2/Ts)(z - 1)/(z + 1)`` to continuous
   time (norm and stability preserved; it usually makes a ZOH plant's ``D12 = 0`` full
   rank, DESIGN trap 3);
3. remove ``D22`` (design ``K0`` for ``D22 = 0``, then ``K = K0 (I + D22 K0)^{-1}``);
4. scale the states (diagonal balancing; for the LMI additionally the controllability
   Gramian of a near-optimal Riccati closed loop, regularised 1e-6, DESIGN trap 7) and
   normalise ``z`` so that the optimal gamma is about one;
5. solve (:mod:`.lmi` or :mod:`.riccati`);
6. undo 4-2, close the loop on the *original* plant with :func:`lft`, and certify:
   stable and ``hinf_norm(F_l(P, K)) <= gamma_claimed (1 + tol)``, else
   :class:`~spatial_hinf.errors.CertificateError`.
"""

from __future__ import annotations

import time

import control
import numpy as np
import scipy.linalg as sla

from .._validate import check_positive, fail
from ..errors import CertificateError, InfeasibleError, SolverError
from ._common import (
    Partition,
    bilinear_d2c,
    bilinear_scale,
    lft,
    make_ss,
    partition,
    spectral_bound,
    validate_plant,
)
from ._common import balance_states as _balance
from ._common import balanced_pair as _balanced
from ._common import similarity as _similarity
from .lmi import check_solver, disturbance_feedforward, lmi_continuous, lmi_df_discrete
from .norms import hinf_norm
from .result import Certificate, HinfResult
from .riccati import _fi_gains, rank_deficient, riccati_continuous, riccati_discrete

__all__ = ["hinfsyn"]

_METHODS = ("lmi", "riccati")


def _to_continuous(pt: Partition) -> tuple[Partition, float | None]:
    if not pt.discrete:
        return pt, None
    ev = np.linalg.eigvals(pt.A) if pt.n else np.zeros(0)
    if ev.size and np.min(np.abs(ev + 1.0)) < 1e-10:
        raise SolverError(
            "P: the plant has a pole at z = -1, where the bilinear map to continuous time is "
            "undefined; shift it (it is on the unit circle, so the problem is not regular)"
        )
    sc = bilinear_scale(pt.dt)
    a, b, c, d = bilinear_d2c(pt.A, np.hstack([pt.B1, pt.B2]), np.vstack([pt.C1, pt.C2]),
                              np.block([[pt.D11, pt.D12], [pt.D21, pt.D22]]), sc)
    m1, m2, p1, p2 = pt.dims
    cp = Partition(a, b[:, :m1], b[:, m1:], c[:p1], c[p1:], d[:p1, :m1], d[:p1, m1:],
                   d[p1:, :m1], d[p1:, m1:], 0)
    return cp, sc


def _gramian_scaling(pt: Partition, ak, bk, ck, dk, reg: float = 1e-6) -> Partition | None:
    """Closed-loop balanced state coordinates of a near-optimal (Riccati) closed loop.

    With the plant blocks ``Wc``, ``Wo`` of the closed-loop controllability and
    observability Gramians (regularised by ``reg`` times their largest eigenvalue),
    ``x = T x~`` makes both equal and diagonal (Moore's balancing), so that ``R`` and
    ``S`` of the elimination LMI are balanced too. (Balancing with ``Wc`` alone, as first
    measured, leaves ``C1`` huge when the reference weight spans 1e6.)
    """
    n = pt.n
    acl = np.block([[pt.A + pt.B2 @ dk @ pt.C2, pt.B2 @ ck], [bk @ pt.C2, ak]])
    bcl = np.vstack([pt.B1 + pt.B2 @ dk @ pt.D21, bk @ pt.D21])
    ccl = np.hstack([pt.C1 + pt.D12 @ dk @ pt.C2, pt.D12 @ ck])
    if np.max(np.linalg.eigvals(acl).real) >= 0:
        return None
    try:
        wc = sla.solve_continuous_lyapunov(acl, -bcl @ bcl.T)[:n, :n]
        wo = sla.solve_continuous_lyapunov(acl.T, -ccl.T @ ccl)[:n, :n]
    except (np.linalg.LinAlgError, ValueError):
        return None
    return _balanced(pt, wc, wo, reg)


def _gramian_scaling_discrete(P, base: Partition, K, nmeas, ncon, reg: float = 1e-6):
    """Discrete analogue of :func:`_gramian_scaling` (closed loop on the original plant)."""
    n = base.n
    cl = lft(P, K, nmeas, ncon)
    acl = np.asarray(cl.A, dtype=float)
    bcl = np.asarray(cl.B, dtype=float)
    if spectral_bound(acl, True) >= 1.0:
        return None
    ccl = np.asarray(cl.C, dtype=float)
    wc = sla.solve_discrete_lyapunov(acl, bcl @ bcl.T)[:n, :n]
    wo = sla.solve_discrete_lyapunov(acl.T, ccl.T @ ccl)[:n, :n]
    return _balanced(base, wc, wo, reg)


def _df_preconditioned(dpt: Partition) -> tuple[Partition, float]:
    """Coordinates for the discrete DF LMI: ``x = T x~`` with ``T^T X T = I`` for the
    full-information Riccati solution ``X`` of the z-normalised plant at a verified level
    near the optimum (so that the LMI's ``R = g P^{-1}`` is close to ``g I``), regularised
    1e-11 relative; and that level ``g0`` (1 and diagonal balancing if it fails)."""
    base = _balance(dpt)
    try:
        od = riccati_discrete(base, gamma_tol=1e-3)
    except (InfeasibleError, SolverError, np.linalg.LinAlgError, ValueError):
        return base, 1.0
    g0 = float(od.gamma)
    sol = _fi_gains(base.A, base.B1, base.B2, base.C1 / g0, base.D11 / g0, base.D12 / g0,
                    1.0 + 1e-3)
    if sol is None or not np.isfinite(g0) or g0 <= 0:
        return base, g0 if np.isfinite(g0) and g0 > 0 else 1.0
    x = 0.5 * (sol[0] + sol[0].T)
    lam, v = np.linalg.eigh(x)
    # measured on the wafer-stage tracking plant: 1e-11 leaves R within 2e-3..40 and solves
    # in 15 Clarabel iterations; 1e-8 left R spanning 1e7 (24 iterations, 50 % slower)
    lam = np.maximum(lam, 0.0) + 1e-11 * max(float(lam[-1]), 1e-300)
    t = v / np.sqrt(lam)
    ti = (v * np.sqrt(lam)).T
    return _similarity(base, t, ti), g0


def _scale_z(pt: Partition, g0: float) -> Partition:
    return pt.replace(C1=pt.C1 / g0, D11=pt.D11 / g0, D12=pt.D12 / g0)


def _descriptor_to_ss(ek, ak, bk, ck, dk, sc: float | None):
    """Continuous descriptor controller -> standard form (continuous, or discrete by the
    bilinear map ``s = sc (z - 1)/(z + 1)``, which needs only ``sc E - A`` invertible)."""
    if ak.size == 0:
        return ak, bk, ck, dk
    if sc is None:
        return np.linalg.solve(ek, ak), np.linalg.solve(ek, bk), ck, dk
    lu = sla.lu_factor(sc * ek - ak)
    ad = sla.lu_solve(lu, sc * ek + ak)
    bd = sla.lu_solve(lu, bk)
    cd = ck @ (np.eye(ak.shape[0]) + ad)
    return ad, bd, cd, dk + ck @ bd


def _restore_d22(ak, bk, ck, dk, d22):
    """``K = K0 (I + D22 K0)^{-1}`` in state space (K0 designed for ``D22 = 0``)."""
    if not np.any(d22):
        return ak, bk, ck, dk
    e = np.linalg.inv(np.eye(dk.shape[0]) + dk @ d22)
    return (ak - bk @ d22 @ e @ ck, bk @ (np.eye(d22.shape[0]) - d22 @ e @ dk), e @ ck, e @ dk)


def _certify(P, K, nmeas, ncon, claimed: float, tol: float, resid: float | None):
    cl = lft(P, K, nmeas, ncon)
    disc = cl.dt not in (0, None, False)
    a = np.asarray(cl.A, dtype=float)
    sb = spectral_bound(a, disc)
    stable = bool(sb < 1.0) if disc else bool(sb < 0.0)
    norm = hinf_norm(cl) if stable else np.inf
    cert = Certificate(float(sb), stable, float(norm), float(claimed), float(tol), resid)
    return cl, cert


def hinfsyn(
    P: control.StateSpace,
    nmeas: int,
    ncon: int,
    *,
    method: str = "lmi",
    solver: str = "CLARABEL",
    gamma_tol: float = 1e-4,
    regularisation: float = 1e-6,
    domain: str = "continuous",
    structure: str = "auto",
) -> HinfResult:
    """H-infinity synthesis with an independently certified result.

    Minimises ``||F_l(P, K)||_inf`` over internally stabilising ``K`` (``u = K y``; the
    last ``ncon`` inputs of ``P`` are controls, its last ``nmeas`` outputs measurements).
    This is the synthesis step of de Rozario et al. (IFAC 2017), applied to the preview
    plant of their eq. (9) to minimise the spatial norm of eq. (7).

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant, continuous (``dt = 0``) or discrete (``dt = Ts``).
    nmeas, ncon : int
        Number of measurements and controls (``1 <= . < number of outputs/inputs``).
    method : {"lmi", "riccati"}
        ``"lmi"``: bounded-real-lemma elimination LMIs (Gahinet & Apkarian 1994) solved
        with cvxpy, gamma minimised directly. ``"riccati"``: Glover & Doyle (1988)
        two-Riccati gamma-iteration (geometric bisection, bounded steps); discrete plants
        whose discrete ``D12``/``D21`` have full rank are solved directly with the
        discrete FI and full-control Riccati equations, every level verified by the
        closed-loop norm (the bilinear path remains the fallback).
    solver : str
        cvxpy SDP solver for ``method="lmi"`` (``"CLARABEL"``, ``"SCS"``, ...). Ignored
        for ``"riccati"``.
    gamma_tol : float
        Relative gamma accuracy (bisection width / LMI back-off) and certification
        tolerance.
    regularisation : float
        Relative ``eps`` of the output/input augmentation used by the Riccati method for
        singular problems (rank-deficient ``D12``/``D21`` after the bilinear map).
    domain : {"discrete", "continuous"}
        For discrete plants and ``method="lmi"``: pose the LMIs in discrete time (DESIGN
        section 8 formulas) or, default, in the bilinear continuous domain (exact, and
        measured better conditioned on 10 kHz plants whose poles crowd ``z = 1``). Both are
        slow to converge when the optimum lies at infinity in the LMI variables (singular
        Riccati solutions; e.g. the SB10DD example). Ignored for continuous plants.

    structure : {"auto", "general"}
        For ``method="lmi"``: ``"auto"`` detects disturbance-feedforward plants (``D21``
        square and invertible, ``A - B1 D21^{-1} C2`` stable; e.g. preview feedforward,
        ``y = w``), whose output-feedback optimum is the full-information one, and solves
        them with one Lyapunov matrix (discrete plants in discrete time); ``"general"``
        always uses the two-matrix elimination LMIs. Ignored for ``"riccati"``.

    Returns
    -------
    HinfResult
        Controller with the plant's ``dt``, certified gamma, closed loop, certificate.

    Raises
    ------
    InputError
        Bad plant, ``nmeas``, ``ncon``, ``method``, ``solver`` or ``gamma_tol``.
    InfeasibleError
        No stabilising controller exists (the message points at the failing assumption).
    SolverError
        The numerical solver failed (status and what to try are in the message).
    CertificateError
        The controller failed independent verification (unstable closed loop or norm
        above the claimed bound).

    References
    ----------
    P. Gahinet and P. Apkarian, Int. J. Robust Nonlinear Control 4 (1994) 421-448.
    K. Glover and J. C. Doyle, Systems & Control Letters 11 (1988) 167-172.
    N. A. Bruinsma and M. Steinbuch, Systems & Control Letters 14 (1990) 287-293 (the
    norm used for the certificate).
    E. de Rozario et al., "Global feedforward control of spatio-temporal mechanical
    systems", IFAC 2017, eqs. (7), (9).
    """
    t0 = time.perf_counter()
    validate_plant(P, nmeas, ncon)
    if not isinstance(method, str) or method.lower() not in _METHODS:
        raise fail("method", f"one of {list(_METHODS)}", repr(method))
    method = method.lower()
    solver_name = check_solver(solver) if method == "lmi" else None
    gamma_tol = check_positive("gamma_tol", gamma_tol)
    if gamma_tol >= 1.0:
        raise fail("gamma_tol", "a relative tolerance below 1", gamma_tol)
    regularisation = check_positive("regularisation", regularisation)
    if domain not in ("discrete", "continuous"):
        raise fail("domain", "'discrete' or 'continuous'", repr(domain))
    if structure not in ("auto", "general"):
        raise fail("structure", "'auto' or 'general'", repr(structure))

    from .assumptions import infeasibility_hint

    # necessary conditions first (PBH): no stabilising controller exists otherwise, and an
    # SDP solver tends to report a numerical failure instead of infeasibility. (Past this
    # point the hint is empty, so a solver's InfeasibleError is passed on as it is.)
    hint = infeasibility_hint(P, nmeas, ncon)
    if hint:
        raise InfeasibleError(f"no internally stabilising controller exists: {hint}")
    pt = partition(P, nmeas, ncon)
    ptc, sc = _to_continuous(pt)
    d22 = ptc.D22.copy()
    work = _balance(ptc.replace(D22=np.zeros_like(ptc.D22)))

    resid = None
    direct = None
    if method == "riccati" and pt.discrete and pt.n and not any(rank_deficient(pt)):
        # regular in discrete time: discrete two-Riccati formulas directly (no bilinear
        # map, whose D12 = P12(z = -1) can be nearly singular although the discrete D12
        # has full rank); every level verified by the closed-loop norm. Falls back to
        # the bilinear path if it fails or does not certify.
        try:
            od = riccati_discrete(_balance(pt.replace(D22=np.zeros_like(pt.D22))),
                                  gamma_tol=gamma_tol)
            Kd = make_ss(*_restore_d22(od.ak, od.bk, od.ck, od.dk, pt.D22), P.dt)
            cld, certd = _certify(P, Kd, nmeas, ncon, od.gamma, max(gamma_tol, 1e-6), None)
            if certd.ok:
                direct = (Kd, cld, certd, od)
        except (InfeasibleError, SolverError, np.linalg.LinAlgError, ValueError):
            direct = None
    if direct is not None:
        K, cl, cert, od = direct
        # discrete two-Riccati path (regular in discrete time)
        return _result(K, cl, cert, od.gamma_lower, method, None, "converged",
                       od.iterations, t0)
    if method == "riccati":
        out = riccati_continuous(work, gamma_tol=gamma_tol, regularisation=regularisation)
        ek = out.ek
        ak, bk, ck, dk = out.ak, out.bk, out.ck, out.dk
        claimed = out.gamma
        glow = None if out.regularised else out.gamma_lower
        status = "converged_regularised" if out.regularised else "converged"
        iters = out.iterations
    elif structure == "auto" and pt.discrete and (di := disturbance_feedforward(pt)) is not None:
        # discrete disturbance-feedforward problem (e.g. preview feedforward, y = w): one
        # Lyapunov matrix in discrete time (the bilinear image's D12 = P12(-1) may vanish)
        dpt = pt.replace(D22=np.zeros_like(pt.D22))
        base, g0 = _df_preconditioned(dpt)
        # (D21, hence D21^{-1}, is invariant under the state scaling)
        lo = lmi_df_discrete(_scale_z(base, g0), di, solver=solver_name, gamma_tol=gamma_tol)
        ek = np.eye(lo.ak.shape[0])
        ak, bk, ck, dk = lo.ak, lo.bk, lo.ck, lo.dk
        claimed, glow = lo.gamma * g0, lo.gamma_opt * g0
        status, iters, resid = lo.status, lo.iterations, None
        sc, d22 = None, pt.D22
    else:
        lmi_discrete = pt.discrete and domain == "discrete"
        base = pt.replace(D22=np.zeros_like(pt.D22)) if lmi_discrete else work
        bases = [base]
        g0 = 1.0
        try:
            pre = riccati_continuous(work, gamma_tol=1e-2, regularisation=regularisation)
            g0 = pre.gamma
            if lmi_discrete:
                kp = _restore_d22(*_descriptor_to_ss(pre.ek, pre.ak, pre.bk, pre.ck, pre.dk, sc),
                                  d22)
                scaled = _gramian_scaling_discrete(P, base, make_ss(*kp, P.dt), nmeas, ncon)
            else:
                ek0 = pre.ek
                a0, b0 = np.linalg.solve(ek0, pre.ak), np.linalg.solve(ek0, pre.bk)
                scaled = _gramian_scaling(work, a0, b0, pre.ck, pre.dk)
            if scaled is not None:
                bases.insert(0, scaled)
        except (InfeasibleError, np.linalg.LinAlgError, ValueError):
            pass  # the LMI decides feasibility itself; only the preconditioning is lost
        if not np.isfinite(g0) or g0 <= 0:
            g0 = 1.0

        def run_lmi(b: Partition):
            alpha = 1.0
            if not lmi_discrete and b.n:
                # frequency normalisation s' = s / alpha (H-inf norm unchanged): eigenvalues
                # of order one instead of up to 2/Ts
                alpha = max(float(np.max(np.abs(np.linalg.eigvals(b.A)))), 1e-300)
                ra = np.sqrt(alpha)
                b = b.replace(A=b.A / alpha, B1=b.B1 / ra, B2=b.B2 / ra, C1=b.C1 / ra,
                              C2=b.C2 / ra)
            return lmi_continuous(_scale_z(b, g0), solver=solver_name, gamma_tol=gamma_tol,
                                  discrete=lmi_discrete, structure=structure), alpha

        # the Gramian-scaled coordinates first; the plain (diagonally balanced) ones if
        # that fails or misses gamma_tol (measured on seeded random plants: either can be
        # the better conditioned one); the better verified controller is kept
        lo = alpha = None
        err: Exception | None = None
        for b in bases:
            try:
                cand = run_lmi(b)
            except SolverError as exc:
                err = exc
                continue
            if lo is None or cand[0].norm < lo.norm:
                lo, alpha = cand
            if lo.norm <= lo.gamma_opt * (1.0 + gamma_tol):
                break
        if lo is None:
            raise err if err is not None else SolverError("LMI: no coordinates solved")
        ek = np.eye(lo.ak.shape[0])
        ra = np.sqrt(alpha)
        ak, bk, ck, dk = lo.ak * alpha, lo.bk * ra, lo.ck * ra, lo.dk
        claimed = lo.gamma * g0
        glow = lo.gamma_opt * g0
        status = lo.status
        iters = lo.iterations
        resid = lo.residual
        if lmi_discrete:
            sc = None  # controller is already discrete
            d22 = pt.D22
    def finish(ek, ak, bk, ck, dk, claimed, sc_, d22_):
        if sc_ is not None:
            try:
                ak, bk, ck, dk = _descriptor_to_ss(ek, ak, bk, ck, dk, sc_)
            except (np.linalg.LinAlgError, ValueError):
                raise SolverError(
                    "controller has a pole at s = 2/Ts, which has no discrete counterpart; "
                    "retry with a slightly different gamma_tol"
                ) from None
        else:
            ak, bk, ck, dk = _descriptor_to_ss(ek, ak, bk, ck, dk, None)
        # the bilinear map commutes with the constant D22 shift, so restore it last
        ak, bk, ck, dk = _restore_d22(ak, bk, ck, dk, d22_)
        K = make_ss(ak, bk, ck, dk, P.dt)
        cl, cert = _certify(P, K, nmeas, ncon, claimed, max(gamma_tol, 1e-6), resid)
        return K, cl, cert

    K, cl, cert = finish(ek, ak, bk, ck, dk, claimed, sc, d22)
    if method == "riccati" and status == "converged_regularised":
        # singular problem: the eps-augmented optimum depends on eps; scan a bounded set of
        # eps and keep the best *certified* controller (measured: a fixed eps = 1e-6 was
        # up to 35 % above the LMI on singular continuous plants)
        for reg in (1e-2, 1e-3, 1e-4, 1e-5, 1e-7, 1e-8):
            try:
                o2 = riccati_continuous(work, gamma_tol=gamma_tol, regularisation=reg)
                K2, cl2, cert2 = finish(o2.ek, o2.ak, o2.bk, o2.ck, o2.dk, o2.gamma, sc, d22)
            except (InfeasibleError, SolverError, np.linalg.LinAlgError, ValueError):
                continue
            if cert2.ok and (not cert.ok or cert2.norm < cert.norm):
                K, cl, cert, claimed = K2, cl2, cert2, o2.gamma
                iters += o2.iterations
    if method == "riccati" and not cert.ok:
        # near the optimum the central controller is ill-conditioned (E = I - YX/g^2
        # nearly singular): back off in gamma, a bounded number of times (DESIGN trap 7)
        for bump in (10.0 * gamma_tol, 100.0 * gamma_tol, 1e-2):
            try:
                o2 = riccati_continuous(work, gamma_tol=gamma_tol, regularisation=regularisation,
                                        gamma_fixed=claimed * (1.0 + bump))
            except InfeasibleError:
                continue
            K2, cl2, cert2 = finish(o2.ek, o2.ak, o2.bk, o2.ck, o2.dk, o2.gamma, sc, d22)
            if cert2.ok:
                K, cl, cert, claimed = K2, cl2, cert2, o2.gamma
                break
    if not cert.ok:
        raise CertificateError(
            f"{method} controller failed verification: closed loop "
            f"{'stable' if cert.stable else 'UNSTABLE'} (spectral bound {cert.spectral_bound:.6g}),"
            f" recomputed norm {cert.norm:.8g} vs claimed {claimed:.8g} (tol {gamma_tol:g}); "
            "try the other method, a different solver or a larger gamma_tol"
        )
    return _result(K, cl, cert, glow, method, solver_name, status, iters, t0)


def _result(K, cl, cert, glow, method, solver, status, iters, t0) -> HinfResult:
    """Assemble the certified result; a lower bound above the certified norm is dropped."""
    if glow is not None and not glow <= cert.norm * (1 + 1e-9):
        glow = None  # a numerically false rejection (e.g. gamma_opt = 0): no valid bound
    return HinfResult(K=K, gamma=cert.norm, gamma_lower=glow, closed_loop=cl, method=method,
                      solver=solver, status=status, iterations=int(iters),
                      wall_time=time.perf_counter() - t0, certificate=cert)
