"""The one certificate routine: closed loop on the original plant, stability, own norm.

Every controller that leaves the engine, and every level a search counts as achieved,
passes through :func:`certify` (docs "How hinfsyn works", "never trust a solver's word").
"""

from __future__ import annotations

import control
import numpy as np

from ..errors import InputError
from ..lti import (
    Partition,
    copy_error_loop,
    d22_loop_shift,
    eig_bound,
    eigvals,
    lft,
    make_ss,
    partition,
    plant_copy_loop,
    ss_data,
    strictly_stable,
)
from .norms import hinf_norm
from .result import Certificate

__all__ = ["certify", "disturbance_feedforward", "plant_size", "COPY_RTOL", "ROUNDING_LEVEL"]

#: Relative residual below which a controller is read as a plant copy and snapped to the
#: exact one (which is then what is certified and returned): the copy structure survives
#: the exact reductions only up to their rounding, ``eps`` times the condition of the
#: ``u``/``y`` changes of variables.
COPY_RTOL = 1e-8


#: Norm, relative to the plant's size (:func:`plant_size`), below which a recomputed loop
#: norm is rounding noise (some thousand rounding errors of the plant's data): there it is
#: certified whatever the claim, which is then rounding noise of another realisation.
ROUNDING_LEVEL = 1e-12


def plant_size(pt: Partition) -> float:
    """The size of ``[C1 D11 D12]`` and ``[B1; D11; D21]``: the scale of a loop's norm
    (and the first level of a search)."""
    return max(1e-300, float(np.linalg.norm(np.hstack([pt.C1, pt.D11, pt.D12]), 2)),
               float(np.linalg.norm(np.vstack([pt.B1, pt.D11, pt.D21]), 2)))


def disturbance_feedforward(pt: Partition) -> np.ndarray | None:
    """``D21^{-1}`` if ``pt`` is a disturbance-feedforward (DF) problem, else ``None``.

    DF (Zhou, Doyle & Glover 1996, Sec. 16.7): ``D21`` square and invertible and
    ``A - B1 D21^{-1} C2`` stable, so that a plant copy reconstructs ``w`` from ``y``
    exactly and the output-feedback optimum is the full-information one. Preview
    feedforward plants are of this kind (paper eq. (9): ``y`` is the previewed reference).
    """
    m1, _, _, p2 = pt.dims
    if m1 != p2 or m1 == 0 or np.any(pt.D22) or np.linalg.cond(pt.D21) > 1e8:
        return None
    di = np.linalg.inv(pt.D21)
    if pt.n and not strictly_stable(eigvals(pt.A - pt.B1 @ di @ pt.C2), pt.dt):
        return None
    return di


def certify(P: control.StateSpace, K: control.StateSpace, nmeas: int, ncon: int,
            claimed: float, tol: float, max_pole_ratio: float, snap: bool = True,
            ideal: bool = False) -> tuple[control.StateSpace, control.StateSpace, Certificate]:
    """``(K, F_l(P, K), certificate)`` for a controller of the original plant ``P``.

    A disturbance-feedforward controller that copies the plant (to
    :func:`~spatial_hinf.lti.plant_copy_loop`'s tolerance) is first snapped to the copy
    ``A_K = A_f + B2 C_K``, ``B_K = B_f + B2 D_K``: in exact arithmetic the copy's error
    states ``x - x^`` are then uncontrollable from ``w`` (with the stable dynamics
    ``A_f = A - B1 D21^{-1} C2``) and the closed loop is block triangular. The snapped
    matrices are rounded, though, and with a high-gain ``C_K`` the rounding excites the
    error states measurably; so the norm is that of the snapped matrices' own loop in the
    coordinates ``(x^, e)`` (:func:`~spatial_hinf.lti.copy_error_loop`), where the
    excitation is formed in extended precision instead of cancelling, at a rounding error
    of ``eps`` times the gain, in the full loop's response. A near-copy is not such a loop
    (its error states are excited), so the snapped controller is returned only when it
    certifies; otherwise ``K`` is judged on its full loop. ``snap=False`` judges a copy
    built exactly by the caller on the ``n``-state reduction with its own matrices:
    recomputing ``A_f + B2 C_K`` in badly scaled coordinates rounds at the level of a
    nearly exact tracking loop's norm. ``ideal=True`` judges the snapped copy on that
    reduction too, the norm of the exact copy: what a gamma search compares its levels by
    (the level's central controller is a copy in exact arithmetic), at the cost of an
    ``n``-state loop instead of a ``2n``-state one.
    """
    pt = partition(P, nmeas, ncon)
    if np.any(pt.D22) and disturbance_feedforward(pt.replace(D22=0 * pt.D22)) is not None:
        # F_l(P, K) = F_l(P0, K0) with D22 = 0 and K0 = K (I - D22 K)^{-1}: certified on the
        # disturbance-feedforward pair, K returned as the (snapped) K0 shifted back
        p0 = pt.replace(D22=np.zeros_like(pt.D22)).to_ss()
        k0 = make_ss(*d22_loop_shift(ss_data(K), -pt.D22), P.dt)
        k0, _, cert = certify(p0, k0, nmeas, ncon, claimed, tol, max_pole_ratio, snap, ideal)
        if cert.ok:
            K = make_ss(*d22_loop_shift(ss_data(k0), pt.D22), P.dt)
            return K, lft(P, K, nmeas, ncon), cert
    di = disturbance_feedforward(pt)
    if di is not None:
        bf = pt.B1 @ di
        af = pt.A - bf @ pt.C2
        ak, bk, ck, dk = ss_data(K)
        own = plant_copy_loop(pt, af, bf, ak, bk, ck, dk, rtol=COPY_RTOL)
        if own is not None and not snap:
            ev = np.concatenate([eigvals(own[0]), eigvals(af)])
            return _judge(P, pt, K, nmeas, ncon, claimed, tol, max_pole_ratio, ev, own)
        if own is not None:
            sa, sb = af + pt.B2 @ ck, bf + pt.B2 @ dk
            ks = make_ss(sa, sb, ck, dk, P.dt)
            if ideal:
                loop = plant_copy_loop(pt, af, bf, sa, sb, ck, dk, rtol=np.inf)
                ev = np.concatenate([eigvals(loop[0]), eigvals(af)])
            else:
                loop = copy_error_loop(pt, sa, sb, ck, dk)
                ev = eigvals(loop[0])
            out = _judge(P, pt, ks, nmeas, ncon, claimed, tol, max_pole_ratio, ev, loop)
            if out[2].ok:
                return out
    return _judge(P, pt, K, nmeas, ncon, claimed, tol, max_pole_ratio, None, None)


def _judge(P, pt, K, nmeas, ncon, claimed, tol, max_pole_ratio, ev, red):
    """Certificate of ``K`` on its full loop, or on the exact reduction ``red`` (``pt``:
    ``P``'s partition, whose size sets the rounding floor)."""
    try:
        cl = lft(P, K, nmeas, ncon)
    except InputError as exc:  # ill-posed interconnection (I - D22 D_K singular)
        nan = float("inf")
        return K, None, Certificate(nan, False, nan, float(claimed), float(tol), None, None,
                                    str(exc))
    disc = cl.dt not in (0, None, False)
    if ev is None:
        ev = eigvals(np.asarray(cl.A, dtype=float))
    sb = eig_bound(ev, disc)
    stable = bool(np.all(np.isfinite(ev))) and bool(sb < 1.0 if disc else sb < 0.0)
    ratio = None
    ap = np.asarray(P.A, dtype=float)
    if not disc and ap.size and ev.size:
        rp = float(np.max(np.abs(eigvals(ap))))
        ratio = float(np.max(np.abs(ev))) / rp if rp > 0 else None
    norm = np.inf
    if stable:
        norm = hinf_norm(cl if red is None else make_ss(*red, P.dt))
    floor = ROUNDING_LEVEL * plant_size(pt)
    cert = Certificate(float(sb), stable, float(norm), float(claimed), float(tol), None, ratio,
                       "", max_pole_ratio, floor)
    return K, cl, cert
