"""Plants shared by the synthesis tests and ``benchmarks/solvers.py``.

* :func:`sb10dd_example`: the SLICOT SB10DD example (discrete, n = 6), vendored in
  ``tests/data``.
* Issue 14's problem classes (mixed sensitivity with integral action) are in
  ``tests/_problem_classes.py``.
* :func:`random_plant`: seeded random generalized plants (continuous or discrete, regular
  or singular), stabilisable/detectable by construction.
* :func:`flexible_preview_plant`: a stand-in for the lead's wafer-stage preview plant
  (DESIGN section 7, eq. (9) of de Rozario et al. 2017): 3 rigid + 6 lightly damped
  flexible modes (500-2500 Hz, zeta 0.5-2 %), 4 force inputs, ZOH at 10 kHz, made
  stabilisable by the right coprime factor ``N`` of ``G_eta = N M^{-1}``
  (``N = (A + B F, B, C, 0)``), tau = 5 samples of preview, optional 1e6-gain weight.
"""

from __future__ import annotations

import os
from pathlib import Path

import control
import numpy as np
import scipy.linalg as sla

TS = 1e-4


DATA_DIR = Path(__file__).resolve().parent / "data"
#: Optimal level of the SB10DD example plant (DESIGN section 10: bisection with stability
#: checks and, independently, bilinear map + SB10AD; see tests/data/README.md)
SB10DD_GAMMA_OPT = 111.29319


def reference_dir() -> Path | None:
    """Directory holding ``SB10DD.dat``, or ``None``.

    ``$SPATIAL_HINF_REFERENCE`` first (an override, e.g. for other SLICOT data), then the
    copy vendored in ``tests/data`` (so a fresh clone runs the SB10DD tests), then
    ``../shared/reference`` next to the repository.
    """
    cand = [DATA_DIR, Path(__file__).resolve().parents[1].parent / "shared" / "reference"]
    env = os.environ.get("SPATIAL_HINF_REFERENCE")
    if env:
        cand.insert(0, Path(env))
    for c in cand:
        if (c / "SB10DD.dat").is_file():
            return c
    return None


def sb10dd_example() -> tuple[control.StateSpace, int, int]:
    """SLICOT SB10DD example plant ``(P, nmeas, ncon)``; gamma_opt :data:`SB10DD_GAMMA_OPT`.

    Read from :func:`reference_dir` (``tests/data/SB10DD.dat``, see ``tests/data/README.md``
    for its source and licence).
    """
    ref = reference_dir()
    if ref is None:
        raise FileNotFoundError(f"SB10DD.dat not found ({DATA_DIR}, ../shared/reference or "
                                "$SPATIAL_HINF_REFERENCE)")
    tok = (ref / "SB10DD.dat").read_text().split()
    i = tok.index("DATA") + 1
    n, m, p, ncon, nmeas = (int(x) for x in tok[i : i + 5])
    v = np.array([float(x.replace("D", "E")) for x in tok[i + 5 :]])
    a = v[: n * n].reshape(n, n)
    v = v[n * n :]
    b = v[: n * m].reshape(n, m)
    v = v[n * m :]
    c = v[: p * n].reshape(p, n)
    v = v[p * n :]
    d = v[: p * m].reshape(p, m)
    return control.StateSpace(a, b, c, d, 1.0), nmeas, ncon


def random_plant(
    seed: int,
    *,
    n: int | None = None,
    discrete: bool | None = None,
    singular: bool | None = None,
) -> tuple[control.StateSpace, int, int]:
    """Seeded random plant, stabilisable from u and detectable from y by construction.

    Stable, lightly unstable and marginal poles are mixed; ``B2`` and ``C2`` are dense
    random (generic, hence controllable/observable). "Singular" means ``D12 = 0`` and
    ``D21 = 0`` (strictly proper, as a ZOH model) for discrete plants, and ``D12 = 0``
    only (full-rank ``D21``) for continuous ones.
    """
    rng = np.random.default_rng(seed)
    if n is None:
        n = int(rng.integers(2, 9))
    if discrete is None:
        discrete = bool(seed % 2)
    if singular is None:
        singular = bool((seed // 2) % 3 == 0)
    m1 = int(rng.integers(1, 4))
    m2 = int(rng.integers(1, 3))
    p2 = int(rng.integers(1, 3))
    p1 = int(rng.integers(1, 4))
    # poles: mostly stable, a few unstable
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    re = -np.abs(rng.standard_normal(n)) * rng.choice([0.1, 1.0, 3.0], n)
    re[rng.random(n) < 0.2] *= -0.3  # some unstable poles
    a = q @ np.diag(re) @ q.T + 0.5 * (lambda x: x - x.T)(rng.standard_normal((n, n)))
    if discrete:
        a = sla.expm(0.3 * a)
    b1 = rng.standard_normal((n, m1))
    b2 = rng.standard_normal((n, m2))
    c1 = rng.standard_normal((p1, n))
    c2 = rng.standard_normal((p2, n))
    d11 = 0.3 * rng.standard_normal((p1, m1))
    if singular:
        d12 = np.zeros((p1, m2))
        d21 = np.zeros((p2, m1)) if discrete else rng.standard_normal((p2, m1))
        if not discrete and m1 < p2:  # keep D21 full row rank
            d21 = np.zeros((p2, m1))
    else:
        p1 = max(p1, m2)
        c1 = rng.standard_normal((p1, n))
        d11 = 0.3 * rng.standard_normal((p1, m1))
        m1 = max(m1, p2)
        b1 = rng.standard_normal((n, m1))
        d11 = 0.3 * rng.standard_normal((p1, m1))
        d12 = rng.standard_normal((p1, m2))
        d21 = rng.standard_normal((p2, m1))
    d22 = 0.2 * rng.standard_normal((p2, m2)) if seed % 5 == 0 else np.zeros((p2, m2))
    bb = np.hstack([b1, b2])
    cc = np.vstack([c1, c2])
    dd = np.block([[d11, d12], [d21, d22]])
    P = control.StateSpace(a, bb, cc, dd, 1.0 if discrete else 0)
    return P, p2, m2


def _ss(a, b, c, d, dt):
    return control.StateSpace(np.atleast_2d(a), np.atleast_2d(b), np.atleast_2d(c),
                              np.atleast_2d(d), dt)


def _weight(kind: str) -> control.StateSpace:
    """SISO reference weight f (continuous), discretised by ZOH at 10 kHz."""
    w1 = 2 * np.pi * 1000.0
    lp = control.tf([w1**2], [1, 2 * 0.7 * w1, w1**2])
    f = lp
    if kind == "1e6":
        z = 2 * np.pi * 300.0
        p = 2 * np.pi * 0.3
        f = lp * control.tf([1, z], [1, p]) ** 2 * (p / z) ** 2 * 1e6
    return control.ss(control.c2d(control.ss(f), TS, "zoh"))


def flexible_preview_plant(
    weight: str = "lowpass", tau: int = 5, seed: int = 7, n_ref: int = 1
):
    """Discrete 10 kHz preview feedforward plant (DESIGN section 7), ``(P, nmeas, ncon)``.

    Parameters
    ----------
    weight : {"lowpass", "1e6"}
        Reference weight ``f``: 1 kHz 2nd-order low-pass, or that times
        ``((s + 2 pi 300)/(s + 2 pi 0.3))^2`` normalised to DC gain 1e6.
    tau : int
        Preview samples.
    n_ref : int
        Number of referenced rigid-body channels ``n_0`` (1 = heave, the paper's global
        case: 25 states with the low-pass weight, 27 with the 1e6 weight).
    """
    rng = np.random.default_rng(seed)
    n_rig, n_flex, n_u = 3, 6, 4
    nm = n_rig + n_flex
    fr = np.linspace(500.0, 2500.0, n_flex) * (1 + 0.05 * rng.standard_normal(n_flex))
    om = np.concatenate([np.zeros(n_rig), 2 * np.pi * fr])
    zeta = np.concatenate([np.zeros(n_rig), rng.uniform(0.005, 0.02, n_flex)])
    # corner actuators of a 0.44 x 0.36 m plate; rigid shapes 1, x, y
    xy = np.array([[-0.2, -0.16], [0.2, -0.16], [0.2, 0.16], [-0.2, 0.16]])
    r = np.vstack([np.ones(n_u), xy[:, 0] * 4, xy[:, 1] * 4, rng.standard_normal((n_flex, n_u))])
    r /= 20.0  # modal mass 20 kg
    # per mode: ZOH of 1/(s^2 + 2 zeta w s + w^2), then the sampling zero (z - zeta_i)
    # replaced by (1 - zeta_i) z (DESIGN trap 2); states (eta_k, eta_{k-1}) per mode
    a = np.zeros((2 * nm, 2 * nm))
    b = np.zeros((2 * nm, n_u))
    cc = np.zeros((nm, 2 * nm))
    for i in range(nm):
        gi = control.c2d(control.tf([1.0], [1.0, 2 * zeta[i] * om[i], om[i] ** 2]), TS, "zoh")
        num = np.atleast_1d(np.squeeze(gi.num[0][0]))
        den = np.atleast_1d(np.squeeze(gi.den[0][0]))
        num = num[-2:] / den[0]
        den = den / den[0]
        n1 = num[0] + num[1]  # b1 (1 - zeta_i) with zeta_i = -b0/b1
        j = 2 * i
        a[j, j], a[j, j + 1] = -den[1], -den[2]
        a[j + 1, j] = 1.0
        b[j, :] = n1 * r[i]
        cc[i, j] = 1.0
    # stabilising state feedback (rigid modes at a few Hz) by discrete LQR
    q = cc.T @ np.diag([1e2] * n_rig + [1e-2] * n_flex) @ cc + 1e-8 * np.eye(2 * nm)
    rr = 1e-12 * np.eye(n_u)
    xr = sla.solve_discrete_are(a, b, q, rr)
    f = -np.linalg.solve(rr + b.T @ xr @ b, b.T @ xr @ a)
    an = a + b @ f  # N = (A + B F, B, C, 0)
    # spatial factor Lt (upper triangular) and error weight W_e
    gram = np.eye(nm) + 0.2 * (lambda x: x @ x.T)(rng.standard_normal((nm, nm))) / nm
    lt = np.linalg.cholesky(gram).T
    we = np.diag([20.0] * n_rig + [1.0] * n_flex)
    m_out = we @ lt
    wr = _weight(weight)
    aw1, bw1, cw1, dw1 = (np.atleast_2d(np.asarray(x, dtype=float))
                          for x in (wr.A, wr.B, wr.C, wr.D))
    k = n_ref
    aw, bw = np.kron(np.eye(k), aw1), np.kron(np.eye(k), bw1)
    cw, dw = np.kron(np.eye(k), cw1), np.kron(np.eye(k), dw1)
    # delay z^-tau per channel (shift register)
    sh = np.eye(tau, k=-1)
    ad = np.kron(np.eye(k), sh)
    bd = np.kron(np.eye(k), np.eye(tau)[:, :1])
    cd = np.kron(np.eye(k), np.eye(tau)[-1:, :])
    nw, ndl, nn = aw.shape[0], ad.shape[0], an.shape[0]
    e0 = np.vstack([np.eye(k), np.zeros((nm - k, k))])
    A = np.zeros((nw + ndl + nn,) * 2)
    A[:nw, :nw] = aw
    A[nw : nw + ndl, :nw] = bd @ cw
    A[nw : nw + ndl, nw : nw + ndl] = ad
    A[nw + ndl :, nw + ndl :] = an
    B = np.zeros((A.shape[0], k + n_u))
    B[:nw, :k] = bw
    B[nw : nw + ndl, :k] = bd @ dw
    B[nw + ndl :, k:] = b
    C = np.zeros((nm + k, A.shape[0]))
    C[:nm, nw : nw + ndl] = m_out @ e0 @ cd
    C[:nm, nw + ndl :] = -m_out @ cc
    C[nm:, :nw] = cw
    D = np.zeros((nm + k, k + n_u))
    D[nm:, :k] = dw
    return control.StateSpace(A, B, C, D, TS), k, n_u


def wafer_tracking_plant(weight: str = "1e6", tau: int = 5):
    """The library's global preview tracking plant on the wafer-stage benchmark's 3 + 6 mode
    model at 10 kHz (paper eq. (9); issue 5, criteria 4-5), ``(GeneralizedPlant, nmeas, ncon)``.

    Built exactly as :func:`spatial_hinf.design_global_feedforward` builds it (truth mode
    shapes over the wafer, ``W_e = diag(20, 20, 20, 1, ...)``, heave reference), with
    ``y = w`` (a disturbance-feedforward problem).

    Parameters
    ----------
    weight : {"1e6", "lowpass"}
        ``"1e6"``: the default reference weight, a 1 kHz low-pass times a boost spanning
        1e6 in gain (DESIGN trap 4; the boost on the reference path only, ``Q = Q' b^-1``);
        ``"lowpass"``: the paper's literal 1 kHz low-pass (``paper_weights=True``).
    tau : int
        Preview samples.
    """
    import spatial_hinf.feedforward as ff
    from spatial_hinf.plant import coprime_factors, design_model, rigid_feedback, tracking_plant
    from spatial_hinf.spatial import spatial_factor, spatial_gram
    from spatial_hinf.wafer_stage import WaferStage

    if weight not in ("1e6", "lowpass"):
        raise ValueError(f"weight: expected '1e6' or 'lowpass', found {weight!r}")
    ws = WaferStage()
    mc = ws.model(6).select(inputs=range(4))
    Lt = spatial_factor(spatial_gram(lambda xy: ws.truth_shapes(xy, 9), ws.wafer,
                                     quadrature="trapezoid"))
    G = design_model(mc, TS)
    N, _ = coprime_factors(G, rigid_feedback(mc, G))
    Wf, Wu, _ = ff._weights(None, weight == "lowpass", TS)
    P = tracking_plant(N, Lt, Lt[:, :1], W_f=Wf, W_e=ff._paper_We(9), tau=tau, W_u=Wu)
    return P, P.nmeas, P.ncon


def peak_mp(cl) -> float:
    """Largest ``sigma_max`` of a loop on a log grid of frequencies (``s = j w``, or
    ``z = exp(j w Ts)`` up to the Nyquist frequency), in 60-digit arithmetic."""
    import pytest

    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 60
    a, b, c, d = (mp.matrix(np.atleast_2d(np.asarray(x, float)).tolist())
                  for x in (cl.A, cl.B, cl.C, cl.D))
    ts = float(cl.dt) if cl.dt else 0.0
    best = 0.0
    for w in np.logspace(-10, np.log10(np.pi / ts) if ts else 4, 120):
        x = mp.exp(mp.mpc(0, w * ts)) if ts else mp.mpc(0, w)
        m = x * mp.eye(a.rows) - a
        cols = [mp.lu_solve(m, b[:, j]) for j in range(b.cols)]
        g = d + c * mp.matrix([[col[i] for col in cols] for i in range(a.rows)])
        best = max(best, float(mp.svd_c(g, compute_uv=False)[0]))
    return best
