"""``hinfsyn``: one entry point for LMI and Riccati synthesis, with certification.

Pipeline (both methods):

1. validate ``P``, ``nmeas``, ``ncon`` and the options;
2. discrete plants: exact bilinear map ``s = (2/Ts)(z - 1)/(z + 1)`` to continuous
   time (norm and stability preserved; it usually makes a ZOH plant's ``D12 = 0`` full
   rank, DESIGN trap 3); the LMI is also posed in discrete time (``domain="auto"``).
   Singular continuous plants (``D12``/``D21`` rank deficient) go the other way, to
   their Tustin image ``s = tw (z - 1)/(z + 1)``, whose ``D12 = P12(tw)`` is generically
   full rank;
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
from dataclasses import replace as dc_replace

import control
import numpy as np
import scipy.linalg as sla

from .._validate import check_positive, fail
from ..errors import CertificateError, InfeasibleError, InputError, SolverError
from ._common import (
    Partition,
    bilinear_c2d,
    bilinear_d2c,
    bilinear_scale,
    controller_to,
    eig_bound,
    lft,
    make_ss,
    partition,
    plant_copy_loop,
    spectral_bound,
    ss_data,
    validate_plant,
)
from ._common import balance_states as _balance
from ._common import balanced_pair as _balanced
from ._common import similarity as _similarity
from .lmi import (
    check_solver,
    disturbance_feedforward,
    lmi_continuous,
    lmi_df_discrete,
)
from .norms import hinf_norm
from .result import MAX_POLE_RATIO, Certificate, HinfResult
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


def _tustin_scale(a: np.ndarray) -> float:
    """Scale ``tw`` of the Tustin map for a continuous plant: the largest pole modulus (1
    if all are zero), moved off any real pole so that ``tw I - A`` is invertible."""
    ev = np.linalg.eigvals(a) if a.size else np.zeros(0)
    tw = float(np.max(np.abs(ev))) if ev.size else 1.0
    tw = tw if tw > 1e-12 else 1.0
    while ev.size and np.min(np.abs(ev - tw)) < 1e-6 * tw:
        tw *= 1.5
    return tw


def _to_discrete(pt: Partition, tw: float) -> Partition:
    """Tustin image ``s = tw (z - 1)/(z + 1)`` of a continuous partition (``dt = True``)."""
    m1, m2, p1, p2 = pt.dims
    a, b, c, d = bilinear_c2d(pt.A, np.hstack([pt.B1, pt.B2]), np.vstack([pt.C1, pt.C2]),
                              np.block([[pt.D11, pt.D12], [pt.D21, pt.D22]]), tw)
    return Partition(a, b[:, :m1], b[:, m1:], c[:p1], c[p1:], d[:p1, :m1], d[:p1, m1:],
                     d[p1:, :m1], d[p1:, m1:], True)


def _tustin_image(work: Partition, tw: float) -> tuple[Partition, tuple[float, np.ndarray]]:
    """Balanced Tustin image with ``D22 = 0``, and ``(tw, D22)`` to map a controller back.

    The image of a strictly proper ``P22`` has ``D22 = P22(tw) != 0``: designed for
    ``D22 = 0`` and restored before mapping back.
    """
    base = _balance(_to_discrete(work, tw))
    return base.replace(D22=np.zeros_like(base.D22)), (tw, base.D22)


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
    """The controller to return, its closed loop and its certificate.

    A disturbance-feedforward plant-copy controller (in P's coordinates, a copy to
    ``plant_copy_loop``'s tolerance) is certified on the exact reduced loop. The
    reduction holds for an exact copy only: the copy's error states ``x - x^`` are then
    uncontrollable, but a copy to 3.4e-11 excites them (measured on a seeded plant whose
    ``A_f`` has a pole at 0.987: the full loop's norm 1.3e-6 above the reduction's, by a
    dense sweep too). So the controller is snapped to the exact copy ``A_K = A_f + B2
    C_K``, ``B_K = B_f + B2 D_K``, and returned so if that certifies, else as it came.
    """
    pt = partition(P, nmeas, ncon)
    di = None if np.any(pt.D22) else disturbance_feedforward(pt)
    if di is None:
        return _certify_loop(P, K, nmeas, ncon, claimed, tol, resid, None, None)
    bf = pt.B1 @ di
    af = pt.A - bf @ pt.C2
    ak, bk, ck, dk = ss_data(K)
    red = plant_copy_loop(pt, af, bf, ak, bk, ck, dk)
    if red is not None:
        sa, sb = af + pt.B2 @ ck, bf + pt.B2 @ dk
        out = _certify_loop(P, make_ss(sa, sb, ck, dk, P.dt), nmeas, ncon, claimed, tol,
                            resid, af, plant_copy_loop(pt, af, bf, sa, sb, ck, dk))
        if out[2].ok:
            return out
    return _certify_loop(P, K, nmeas, ncon, claimed, tol, resid, af, red)


def _certify_loop(P, K, nmeas, ncon, claimed, tol, resid, af, red):
    """``K``, its closed loop and certificate, on the reduced loop ``red`` if given."""
    cl = lft(P, K, nmeas, ncon)
    disc = cl.dt not in (0, None, False)
    if red is None:
        ev = np.linalg.eigvals(np.asarray(cl.A, dtype=float))
    else:
        # block-triangular in (x, x - x^): the spectrum of the reduction and of A_f
        ev = np.concatenate([np.linalg.eigvals(red[0]), np.linalg.eigvals(af)])
    sb = eig_bound(ev, disc)
    stable = bool(sb < 1.0) if disc else bool(sb < 0.0)
    ratio = None if disc else _pole_ratio(P, ev)
    norm = hinf_norm(cl if red is None else make_ss(*red, P.dt)) if stable else np.inf
    cert = Certificate(float(sb), stable, float(norm), float(claimed), float(tol), resid,
                       ratio)
    return K, cl, cert


def _pole_ratio(P, ev: np.ndarray) -> float | None:
    """Largest modulus of the continuous closed-loop poles ``ev`` over that of ``P``'s."""
    ap = np.asarray(P.A, dtype=float)
    rp = float(np.max(np.abs(np.linalg.eigvals(ap)))) if ap.size else 0.0
    if not rp > 0.0 or not ev.size:
        return None
    return float(np.max(np.abs(ev))) / rp


def hinfsyn(
    P: control.StateSpace,
    nmeas: int,
    ncon: int,
    *,
    method: str = "lmi",
    solver: str = "CLARABEL",
    gamma_tol: float = 1e-4,
    regularisation: float = 1e-6,
    domain: str = "auto",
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
        singular problems (rank-deficient ``D12``/``D21`` after the bilinear map): the
        first of a bounded half-decade scan ``1e-2 .. 1e-8``, each level backed off in
        gamma until its central controller certifies; the best certified one is returned
        (status ``"converged_regularised"``, no lower bound).
    domain : {"auto", "continuous", "discrete"}
        For discrete plants and ``method="lmi"``: pose the LMIs in the bilinear continuous
        domain (exact; measured better conditioned on 10 kHz plants whose poles crowd
        ``z = 1``), in discrete time (DESIGN section 8 formulas; measured better where the
        bilinear image's ``D12 = P12(-1)`` is nearly singular), or, default ``"auto"``, the
        continuous domain first and then the discrete one, the better verified
        controller kept (with Clarabel; with other solvers ``"auto"`` is
        ``"continuous"``). For continuous plants, ``"auto"`` and ``"discrete"`` pose
        singular problems (``D12``/``D21`` rank deficient) on their Tustin image first.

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
        No stabilising controller exists (the message points at the failing PBH test).
    SolverError
        The numerical solver failed (status and what to try are in the message; measured:
        the LMI on 3 of 400 seeded random plants, 2 of them singular), including a method
        that finds no admissible level although the PBH tests pass.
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
    if domain not in ("auto", "discrete", "continuous"):
        raise fail("domain", "'auto', 'discrete' or 'continuous'", repr(domain))
    if structure not in ("auto", "general"):
        raise fail("structure", "'auto' or 'general'", repr(structure))

    from .assumptions import infeasibility_hint

    # the conditions first (PBH): a stabilising controller exists if and only if (A, B2) is
    # stabilisable and (C2, A) detectable; an SDP solver tends to report a numerical
    # failure instead of infeasibility, and a Riccati iteration infeasibility instead of a
    # numerical failure
    hint = infeasibility_hint(P, nmeas, ncon)
    if hint:
        raise InfeasibleError(f"no internally stabilising controller exists: {hint}")
    try:
        return _synthesise(P, nmeas, ncon, method, solver_name, gamma_tol, regularisation,
                           domain, structure, t0)
    except InfeasibleError as exc:
        # (A, B2) stabilisable and (C2, A) detectable: a stabilising controller exists, so a
        # solver's "infeasible" past this point is a numerical failure, not infeasibility
        # (the methods' own advice, "; check stabilisability ...", does not apply here)
        why = str(exc).split("; check stabilisab")[0]
        raise SolverError(
            f"{method}: {why} -- but a stabilising controller exists (the PBH tests pass), so "
            "this is a numerical failure of the method; try the other method, "
            "domain='discrete'/'continuous' or a larger gamma_tol"
        ) from exc


def _synthesise(P, nmeas, ncon, method, solver_name, gamma_tol, regularisation, domain,
                structure, t0) -> HinfResult:
    """The body of :func:`hinfsyn` past validation and the PBH tests."""
    pt = partition(P, nmeas, ncon)
    ptc, sc = _to_continuous(pt)
    d22 = ptc.D22.copy()
    work = _balance(ptc.replace(D22=np.zeros_like(ptc.D22)))

    resid = None
    direct = None
    if method == "riccati" and pt.n and (pt.discrete or any(rank_deficient(work))):
        # regular in discrete time: discrete two-Riccati formulas directly (no bilinear
        # map, whose D12 = P12(z = -1) can be nearly singular although the discrete D12
        # has full rank); every level verified by the closed-loop norm. A singular
        # continuous plant (e.g. D12 = 0) is solved the same way on its Tustin image
        # s = tw (z - 1)/(z + 1), whose D12 = P12(tw) is generically full rank (measured on
        # seeded D12 = 0 plants: the eps-regularised continuous solution was up to 2e-3
        # higher). Falls back to the (regularised) bilinear path if it fails or does not
        # certify.
        # (the Tustin image's result depends on the scale tw although the problem does not:
        # measured on seeded D12 = 0 plants, 1.0155 to 1.89 over tw0 x 0.01..100; the
        # best certified of four scales is kept, each a few ms)
        tw0 = None if pt.discrete else _tustin_scale(work.A)
        for tw in [None] if tw0 is None else [tw0 * f for f in (1.0, 0.3, 3.0, 10.0)]:
            dpt = pt.replace(D22=np.zeros_like(pt.D22)) if tw is None else _to_discrete(work, tw)
            if any(rank_deficient(dpt)):
                continue  # singular in discrete time too: the bilinear path below
            try:
                bal, tx = _balance(dpt.replace(D22=np.zeros_like(dpt.D22)), with_scaling=True)
                od = riccati_discrete(bal, gamma_tol=gamma_tol)
                # in P's state coordinates (a DF plant copy then certifies on the reduced
                # loop)
                kd = _restore_d22(*controller_to(od.ak, od.bk, od.ck, od.dk, tx), dpt.D22)
                if tw is not None:
                    kd = _restore_d22(*bilinear_d2c(*kd, tw), pt.D22)
                Kd = make_ss(*kd, P.dt)
                Kd, cld, certd = _certify(P, Kd, nmeas, ncon, od.gamma,
                                          max(gamma_tol, 1e-6), None)
                if certd.ok and (direct is None or certd.norm < direct[2].norm):
                    direct = (Kd, cld, certd, od)
            except (InfeasibleError, SolverError, np.linalg.LinAlgError, ValueError):
                pass
        tw = tw0
    if direct is not None and tw is None:
        K, cl, cert, od = direct
        # discrete two-Riccati path (regular in discrete time)
        return _result(K, cl, cert, od.gamma_lower, method, None, "converged",
                       od.iterations, t0)
    if method == "riccati":
        try:
            out = riccati_continuous(work, gamma_tol=gamma_tol, regularisation=regularisation)
        except (InfeasibleError, SolverError):
            if direct is None:
                raise
            K, cl, cert, od = direct  # the Tustin image's certified solution stands
            return _result(K, cl, cert, None, method, None, "converged", od.iterations, t0)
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
        # candidate problems (coordinates, posed in discrete time?): for each domain the
        # closed-loop Gramian-scaled coordinates of a coarse Riccati design first, then the
        # plain (diagonally balanced) ones; measured on seeded random plants, either
        # coordinates and either domain can be the better conditioned one, so the
        # candidates are tried in turn until one verifiably meets gamma_tol and the best
        # verified controller is kept
        domains = [False]
        if pt.discrete:
            # (with a first-order solver such as SCS, accurate to ~1e-4 and measured 20-35 s
            # per plant, a second domain is not worth its time: "auto" is continuous then)
            domains = {"continuous": [False], "discrete": [True],
                       "auto": [False, True] if solver_name == "CLARABEL" else [False]}[domain]
        elif domain != "continuous" and any(rank_deficient(work)):
            # singular continuous plant (e.g. D12 = 0): its infimum needs unbounded gain,
            # i.e. (R, S) and the controller LMI's X, Y grow without bound; the Tustin map
            # s = tw (z - 1)/(z + 1) (exact, norm preserving) gives a discrete problem
            # whose D12 = P12(tw) is generically full rank (measured on the seeded D12 = 0
            # plants 24, 48, 84: 5e-4..2.7e-3 above the Riccati value in continuous time,
            # within 2e-5 on the Tustin image); continuous as fallback
            domains = [True, False]
        g0 = 1.0
        pre = None
        try:
            pre = riccati_continuous(work, gamma_tol=1e-2, regularisation=regularisation)
            if any(rank_deficient(work)):
                # the eps-augmented optimum grows with eps: a level far above that of a
                # 100x larger eps is a numerically false rejection of the small eps
                # (measured on a seeded D21-singular discrete plant: 390 at eps = 1e-6,
                # 28.5 at 1e-4 and above, optimum 28.415; as z scale and Gramians it
                # cost the LMI 5e-3)
                try:
                    pb = riccati_continuous(work, gamma_tol=1e-2,
                                            regularisation=1e2 * regularisation)
                    if pb.gamma * 1.1 < pre.gamma:
                        pre = pb
                except (InfeasibleError, np.linalg.LinAlgError, ValueError):
                    pass
            g0 = pre.gamma
        except (InfeasibleError, np.linalg.LinAlgError, ValueError):
            pass  # the LMI decides feasibility itself; only the preconditioning is lost
        if not np.isfinite(g0) or g0 <= 0:
            g0 = 1.0
        pre2 = None
        if not pt.discrete and domains[0]:
            # singular continuous plant: z scale and Gramians of a closer design regularised
            # less to the limit for the continuous fallback, and that z scale for a second
            # Tustin candidate (measured on the seeded D12 = 0 plants 72, 96, 138: 4.6e-5,
            # 5.2e-5, 1.1e-5 above Riccati, against 2.4e-4, 1.1e-4, 5.8e-4 from gamma_tol
            # 1e-2 at eps = 1e-6 alone)
            try:
                pre2 = riccati_continuous(work, gamma_tol=1e-4, regularisation=1e-4)
                if not (np.isfinite(pre2.gamma) and pre2.gamma > 0):
                    pre2 = None
            except (InfeasibleError, np.linalg.LinAlgError, ValueError):
                pre2 = None
        # (coordinates, discrete?, z scale, Tustin scale and image's D22 of a continuous
        # plant posed in discrete time)
        cands: list[tuple[Partition, bool, float, tuple | None]] = []
        img = None
        for disc in domains:
            scaled, gz, gp = None, g0, None
            if disc and not pt.discrete:
                base, img = _tustin_image(work, _tustin_scale(work.A))
            elif disc:
                base = pt.replace(D22=np.zeros_like(pt.D22))
            else:
                base = work
                gp = pre if pre2 is None else pre2
                gz = g0 if pre2 is None else pre2.gamma
            try:
                if disc and pt.discrete and pre is not None:
                    kp = _restore_d22(*_descriptor_to_ss(pre.ek, pre.ak, pre.bk, pre.ck,
                                                         pre.dk, sc), d22)
                    scaled = _gramian_scaling_discrete(P, base, make_ss(*kp, P.dt), nmeas,
                                                       ncon)
                elif gp is not None:
                    a0 = np.linalg.solve(gp.ek, gp.ak)
                    b0 = np.linalg.solve(gp.ek, gp.bk)
                    scaled = _gramian_scaling(work, a0, b0, gp.ck, gp.dk)
            except (np.linalg.LinAlgError, ValueError):
                scaled = None
            cands += [(b, disc, gz, img if disc else None) for b in (scaled, base)
                      if b is not None]
            if disc and not pt.discrete:
                if pre2 is not None:
                    cands.append((base, True, pre2.gamma, img))
                # other Tustin scales, tried only if none above is good (the image's
                # result depends on tw although the problem does not; measured on the
                # seeded D12 = 0 plants 204, 270: 1.1e-4, 1.2e-4 above Riccati with tw,
                # 4.3e-5, 9.3e-5 with these; then on seeds 400-599, not used to choose
                # them: 540 from 3.0e-4 to 1e-6, none worse; singular plants' LMI time
                # +17 %)
                for f in (10.0, 3.0):
                    b_f, img_f = _tustin_image(work, img[0] * f)
                    cands.append((b_f, True, g0, img_f))

        def run_lmi(b: Partition, disc: bool, gz: float, img: tuple | None):
            """LMI on ``b`` with z / gz; the outcome's levels back in P's units."""
            alpha = 1.0
            if not disc and b.n:
                # frequency normalisation s' = s / alpha (H-inf norm unchanged): eigenvalues
                # of order one instead of up to 2/Ts
                alpha = max(float(np.max(np.abs(np.linalg.eigvals(b.A)))), 1e-300)
                ra = np.sqrt(alpha)
                b = b.replace(A=b.A / alpha, B1=b.B1 / ra, B2=b.B2 / ra, C1=b.C1 / ra,
                              C2=b.C2 / ra)
            out = lmi_continuous(_scale_z(b, gz), solver=solver_name, gamma_tol=gamma_tol,
                                 discrete=disc, structure=structure)
            out = dc_replace(out, gamma=out.gamma * gz, gamma_opt=out.gamma_opt * gz,
                             norm=out.norm * gz)
            if not (disc and not pt.discrete):
                return out, alpha, disc
            # Tustin image of a continuous plant: the controller back in continuous time,
            # judged by its norm on the continuous plant (the map is exact, but the
            # controller's pole near z = -1 maps to a fast one, and D22 = P22(tw) returns)
            try:
                kc = bilinear_d2c(*_restore_d22(out.ak, out.bk, out.ck, out.dk, img[1]),
                                  img[0])
            except (np.linalg.LinAlgError, ValueError):
                raise SolverError("LMI controller has a pole at z = -1 of the Tustin image "
                                  "(s = infinity)") from None
            try:
                # on P itself: with a high-gain controller, restoring D22 can be what fails
                # (measured: D_K ~ 1e9, cond(I + D_K D22) = 3e9, closed loop unstable)
                clt = lft(P, make_ss(*_restore_d22(*kc, d22), 0), nmeas, ncon)
                nrm = hinf_norm(clt)
            except (np.linalg.LinAlgError, ValueError, InputError):
                nrm = np.inf
            if not np.isfinite(nrm):
                raise SolverError("LMI controller from the Tustin image does not stabilise "
                                  "the continuous plant (rounding in the map back)")
            ratio = _pole_ratio(P, np.linalg.eigvals(np.asarray(clt.A, dtype=float)))
            if ratio is not None and ratio > MAX_POLE_RATIO:
                raise SolverError(f"LMI controller from the Tustin image: closed loop too "
                                  f"stiff to evaluate (pole ratio {ratio:.3g})")
            return dc_replace(out, ak=kc[0], bk=kc[1], ck=kc[2], dk=kc[3], norm=nrm), 1.0, False

        # per domain, the candidates in turn until one is "good": its verified norm within
        # gamma_tol above its own elimination optimum, and that optimum not above the norm
        # (measured on seeded discrete plants: a continuous-domain optimum 1.6e-4 above a
        # verified norm, itself 5e-5 above the discrete domain's result -- an optimum the
        # solver missed cannot judge its own controller); the next domain only if no
        # candidate was good, the lowest verified norm wins
        def good(c) -> bool:
            return bool(c.norm <= c.gamma_opt * (1.0 + gamma_tol)
                        and c.gamma_opt <= c.norm * (1.0 + max(gamma_tol, 1e-6)))

        lo = alpha = lmi_discrete = None
        err: Exception | None = None
        for disc in domains:
            for b, gz, img in [(b, gz, im) for b, d, gz, im in cands if d == disc]:
                try:
                    cand = run_lmi(b, disc, gz, img)
                except (SolverError, InfeasibleError) as exc:
                    err = exc
                    continue
                if lo is None or cand[0].norm < lo.norm:
                    lo, alpha, lmi_discrete = cand
                if good(cand[0]):
                    break
            if lo is not None and good(lo):
                break
        if lo is None:
            raise err if err is not None else SolverError("LMI: no coordinates solved")
        ek = np.eye(lo.ak.shape[0])
        ra = np.sqrt(alpha)
        ak, bk, ck, dk = lo.ak * alpha, lo.bk * ra, lo.ck * ra, lo.dk
        claimed = lo.gamma
        glow = lo.gamma_opt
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
        return _certify(P, K, nmeas, ncon, claimed, max(gamma_tol, 1e-6), resid)

    K, cl, cert = finish(ek, ak, bk, ck, dk, claimed, sc, d22)

    def backed_off(reg: float, g: float):
        """Central controllers at eps = ``reg`` above ``g``, a bounded number of back-offs.

        Near the optimum the central controller is ill-conditioned (``E = I - YX/g^2``
        nearly singular, or for a singular problem a gain ~ 1/eps^2 whose realisation
        rounds): its recomputed norm can exceed its level (DESIGN trap 7). The first
        certified one, or ``None``.
        """
        for bump in (10.0 * gamma_tol, 100.0 * gamma_tol, 1e-2):
            try:
                o2 = riccati_continuous(work, gamma_tol=gamma_tol, regularisation=reg,
                                        gamma_fixed=g * (1.0 + bump))
                K2, cl2, cert2 = finish(o2.ek, o2.ak, o2.bk, o2.ck, o2.dk, o2.gamma, sc, d22)
            except (InfeasibleError, SolverError, np.linalg.LinAlgError, ValueError):
                continue
            if cert2.ok:
                return K2, cl2, cert2, o2.gamma, o2.iterations
        return None

    if method == "riccati" and not cert.ok:
        if (b := backed_off(regularisation, claimed)) is not None:
            K, cl, cert, claimed, _ = b
    if method == "riccati" and status == "converged_regularised":
        # singular problem: the eps-augmented optimum depends on eps (measured on a seeded
        # D12 = 0 plant: gamma_eps - gamma_inf ~ 36 eps, with a controller gain ~ 1/eps^2
        # whose realisation rounds, so the central controller certifies only a little
        # above its level); scan a bounded half-decade grid of eps, each backed off in
        # gamma until it certifies, and keep the best *certified* controller (measured:
        # a fixed eps = 1e-6 was up to 35 % above the LMI on singular continuous plants;
        # the decade grid without back-offs 3.3e-3 above it on seed 90, 7e-5 now)
        for reg in (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 3e-7, 1e-7, 1e-8):
            try:
                o2 = riccati_continuous(work, gamma_tol=gamma_tol, regularisation=reg)
                K2, cl2, cert2 = finish(o2.ek, o2.ak, o2.bk, o2.ck, o2.dk, o2.gamma, sc, d22)
            except (InfeasibleError, SolverError, np.linalg.LinAlgError, ValueError):
                continue
            c2, it2 = (K2, cl2, cert2, o2.gamma), o2.iterations
            if not cert2.ok and (b := backed_off(reg, o2.gamma)) is not None:
                c2, it2 = b[:4], o2.iterations + b[4]
            if c2[2].ok and (not cert.ok or c2[2].norm < cert.norm):
                K, cl, cert, claimed = c2
                iters += it2
    if method == "riccati" and direct is not None and (not cert.ok or direct[2].norm < cert.norm):
        # singular continuous plant: its Tustin image's discrete solution certified lower
        # than the regularised continuous one (measured: either can be the lower one). No
        # lower bound: the image keeps the zero of P12 at s = infinity, now at z = -1 on
        # the unit circle, where the discrete Riccati tests reject levels falsely (measured:
        # "lower bounds" 1.09 and 1.89 on a plant whose LMI design certifies 1.017)
        K, cl, cert, od = direct
        return _result(K, cl, cert, None, method, None, "converged", iters + od.iterations,
                       t0)
    if not cert.ok:
        stiff = "" if cert.evaluable else (
            f", too stiff to evaluate (pole ratio {cert.pole_ratio:.3g} > {MAX_POLE_RATIO:g})")
        raise CertificateError(
            f"{method} controller failed verification: closed loop "
            f"{'stable' if cert.stable else 'UNSTABLE'} (spectral bound {cert.spectral_bound:.6g}),"
            f" recomputed norm {cert.norm:.8g} vs claimed {claimed:.8g} (tol {gamma_tol:g})"
            f"{stiff}; try the other method, a different solver or a larger gamma_tol"
        )
    return _result(K, cl, cert, glow, method, solver_name, status, iters, t0)


def _result(K, cl, cert, glow, method, solver, status, iters, t0) -> HinfResult:
    """Assemble the certified result; a lower bound above the certified norm is dropped."""
    if glow is not None and not glow <= cert.norm * (1 + 1e-9):
        glow = None  # a numerically false rejection (e.g. gamma_opt = 0): no valid bound
    return HinfResult(K=K, gamma=cert.norm, gamma_lower=glow, closed_loop=cl, method=method,
                      solver=solver, status=status, iterations=int(iters),
                      wall_time=time.perf_counter() - t0, certificate=cert)
