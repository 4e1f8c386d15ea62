"""Preview at linear cost (issue 17 B): the structured full-information Riccati solution
equals the dense one of the augmented plant; the design equals the augmented solve's."""

from __future__ import annotations

import numpy as np
import pytest

from spatial_hinf import WaferStage, design_global_feedforward
from spatial_hinf.lti import eigvals, make_ss, ss_data, trailing_triangular
from spatial_hinf.plant import coprime_factors, design_model, rigid_feedback, tracking_plant
from spatial_hinf.synthesis import norms
from spatial_hinf.synthesis.full_information import FullInformation
from spatial_hinf.synthesis.preview import PreviewFullInformation
from spatial_hinf.synthesis.riccati import dare

Ts = 1e-4


def _random_small(seed: int, n: int = 5, m: int = 1, nu: int = 2, p: int = 3):
    """A stable small disturbance-feedforward plant (y = d), D12 of full column rank."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    B, C = rng.standard_normal((n, m + nu)), rng.standard_normal((p, n))
    D = rng.standard_normal((p, m + nu))
    Cy, Dy = np.zeros((m, n)), np.hstack([np.eye(m), np.zeros((m, nu))])
    return make_ss(A, B, np.vstack([C, Cy]), np.vstack([D, Dy]), 1.0), m, nu


def _dense(pf: PreviewFullInformation, g: float):
    """Dense augmented FI Riccati solution, central gains and w Schur complement."""
    A, B1, B2, C, D11, D12 = pf._aug()
    m = B1.shape[1]
    Bb, Db = np.hstack([B1, B2]), np.hstack([D11, D12])
    R = Db.T @ Db - np.diag(np.r_[np.full(m, g * g), np.zeros(B2.shape[1])])
    X = dare(A, Bb, C.T @ C, R, C.T @ Db)
    H = R + Bb.T @ X @ Bb
    Huu, Huw = H[m:, m:], H[m:, :m]
    Kx = -np.linalg.solve(Huu, B2.T @ X @ A + D12.T @ C)
    Kw = -np.linalg.solve(Huu, Huw)
    return X, Kx, Kw, H[:m, :m] - Huw.T @ np.linalg.solve(Huu, Huw)


@pytest.mark.parametrize("L", [5, 20, 100])
@pytest.mark.parametrize("seed,m", [(1, 1), (2, 1), (3, 2)])
def test_structured_riccati_equals_dense(seed, m, L):
    """X (all blocks), the w Schur complement and the central gains to 1e-10."""
    S, m, nu = _random_small(seed, m=m)
    pf = PreviewFullInformation(S, m, nu, L)
    _, gamma, _, _ = pf.solve(gamma_tol=1e-6)
    for g in (2.0 * gamma, 1.01 * gamma):
        lv = pf.level(g)
        assert lv is not None, pf.why
        X, Kx, Kw, schur = _dense(pf, g)
        s = np.abs(X).max()
        assert np.abs(pf.x_full(lv) - X).max() <= 1e-10 * s
        assert np.abs(lv.schur - schur).max() <= 1e-10 * s
        assert np.abs(lv.Kx - Kx).max() <= 1e-10 * np.abs(Kx).max()
        assert np.abs(lv.Kw - Kw).max() <= 1e-10 * max(np.abs(Kw).max(), 1.0)


def test_structured_test_rejects_what_the_dense_one_rejects():
    """Below the optimum the structured test rejects; the dense solution is then
    indefinite or violates the w condition too."""
    S, m, nu = _random_small(1)
    pf = PreviewFullInformation(S, m, nu, 3)
    _, gamma, _, _ = pf.solve(gamma_tol=1e-6)
    assert pf.level(0.98 * gamma) is None
    try:
        X, _, _, schur = _dense(pf, 0.98 * gamma)
    except np.linalg.LinAlgError:
        return
    assert np.linalg.eigvalsh(X).min() < 0 or np.linalg.eigvalsh(schur).max() >= 0


@pytest.fixture(scope="module")
def wafer():
    ws = WaferStage()
    model = ws.model(6).select(inputs=range(4))
    return ws, model


@pytest.fixture(scope="module")
def preview20(wafer):
    """The wafer-stage global preview problem at tau = 20: the structured solver on the
    small plant, and the plain augmented plant of tracking_plant."""
    from spatial_hinf import feedforward as ff
    from spatial_hinf.spatial import spatial_factor, spatial_gram

    ws, model = wafer
    Lt = spatial_factor(spatial_gram(lambda xy: ws.truth_shapes(xy, 9), ws.wafer))
    G = design_model(model, Ts)
    Wf, Wu, _ = ff._weights(None, False, Ts)
    N, _ = coprime_factors(G, rigid_feedback(model, G))
    args = (N, Lt, Lt[:, [0]])
    kw = {"W_f": Wf, "W_e": ff._paper_We(model.n_modes), "W_u": Wu}
    small = tracking_plant(*args, tau=2, **kw)
    pf = PreviewFullInformation(small.sys, small.nmeas, small.ncon, 18)
    return pf, tracking_plant(*args, tau=20, **kw)


def test_preview_gamma_equals_the_augmented_solve(preview20):
    """Same optimum as FullInformation on the augmented plant (both realisations)."""
    pf, big = preview20
    Q, gamma, lower, _ = pf.solve()
    assert lower < gamma
    for plant in (big.sys, pf.augmented()):
        _, g_aug, _, _ = FullInformation(plant, big.nmeas, big.ncon).solve()
        assert abs(gamma / g_aug - 1.0) <= 1e-8
    assert Q.nstates == pf.augmented().nstates


def _loop(P, Q, z: complex, nz: int, m: int) -> np.ndarray:
    """Closed loop ``w -> z`` of a plant-copy controller at ``z`` (dense evaluation)."""
    a, b, c, d = ss_data(Q)
    cc, dd = P.C[:nz] + P.D[:nz, m:] @ c, P.D[:nz, :m] + P.D[:nz, m:] @ d
    return dd + cc @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b)


def test_preview_controller_equals_the_augmented_one(preview20):
    """At one level the two central controllers give the same closed loop, to 1e-6 of
    gamma in the band that sets the norm, and the same norm to 1e-9.

    Far below the peak (measured: 2e-6 of gamma at 0.05 rad/sample, 0.04 at 1e-5;
    near-exact tracking through the slow weight poles) the central controller's loop is
    set by rounding in *every* solver:
    the dense solves of the two realisations differ from each other there as much as
    from the structured one, so that band is not compared."""
    pf, big = preview20
    _, gamma, _, _ = pf.solve()
    g = 1.001 * gamma
    lv = pf.level(g)
    Qs = pf.controller(lv)
    fi = FullInformation(pf.augmented(), big.nmeas, big.ncon)
    Qd = fi._controller(*fi._gains(g))
    P = pf.augmented()
    for w in (0.3, 1.0, 2.0, 3.0):
        z = np.exp(1j * w)
        diff = _loop(P, Qs, z, pf.nz, pf.m) - _loop(P, Qd, z, pf.nz, pf.m)
        assert np.abs(diff).max() <= 1e-6 * gamma
    ns, nd = pf._exact_norm(Qs), pf._exact_norm(Qd)
    assert abs(ns / nd - 1.0) <= 1e-9
    assert abs(pf.response_peak(lv) / ns - 1.0) <= 1e-8


def test_global_design_uses_the_preview_solver_and_certifies(wafer):
    ws, model = wafer
    d = design_global_feedforward(model, lambda xy: ws.truth_shapes(xy, 9), ws.wafer, tau=12)
    assert d.settings["solver"] == "preview" and d.plant.info["preview_register"] == 10
    assert d.certificate.ok and d.status == "converged"
    assert abs(d.certificate.norm - d.gamma) <= 1e-12 * d.gamma


def test_banded_resolvent_matches_the_dense_evaluation():
    """hinf_norm's frequency response of a loop ending in a shift register."""
    S, m, nu = _random_small(3)
    pf = PreviewFullInformation(S, m, nu, 40)
    lv = pf.level(2.0 * pf.solve(gamma_tol=1e-3)[1])
    a, b, c, d = ss_data(pf.controller(lv))
    assert trailing_triangular(a) == (pf.n, m)
    sig, (many, reg) = norms._discrete_sigma(a, b, c, d)
    assert reg == 40 * m
    w = np.array([0.0, 0.1, 1.0, 30.0])
    assert np.allclose(many(w), [sig(x) for x in w], rtol=1e-12)
    for w in (0.0, 0.1, 1.0, 30.0, np.inf):
        z = (1 + 1j * w) / (1 - 1j * w) if np.isfinite(w) else -1.0
        ref = np.linalg.norm(d + c @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b), 2)
        assert abs(sig(w) / ref - 1.0) <= 1e-12
    ev = np.sort_complex(eigvals(a))
    assert np.allclose(ev, np.sort_complex(np.linalg.eigvals(a)), atol=1e-6)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_limit_is_the_pointwise_bound_and_below_the_optimum(seed):
    """:meth:`limit` is ``max_w ||P11 - P12 P12^+ P11||``: recomputed here on a grid by
    least squares on python-control's evaluation of the plant (a value the polished one
    must reach), and below the dense augmented solve's optimum for every preview."""
    S, m, nu = _random_small(seed, p=4)
    F = S(np.exp(1j * np.linspace(0.0, np.pi, 2001)))[:4].transpose(2, 0, 1)  # (w, z, [d u])
    ref = max(np.linalg.norm(f[:, :m] - f[:, m:] @ np.linalg.lstsq(f[:, m:], f[:, :m],
                                                                      rcond=None)[0], 2)
              for f in F)
    for L in (1, 5, 30):
        pf = PreviewFullInformation(S, m, nu, L)
        lim = pf.limit()
        assert ref * (1 - 1e-12) <= lim <= ref * (1 + 1e-3)
        fi = FullInformation(pf.augmented(), m, nu)
        _, g_aug, _, _ = fi.solve()
        assert lim <= g_aug * (1 + 1e-12)
        # the delay is a unit-modulus factor on w: the augmented plant has the same bound
        assert abs(fi.limit() / lim - 1.0) <= 1e-9
        _, gamma, lower, _ = pf.solve(gamma_tol=1e-6)
        assert lim <= lower <= gamma and abs(gamma / g_aug - 1.0) <= 1e-5


def test_limit_is_zero_when_every_output_direction_is_actuated():
    S, m, nu = _random_small(4, nu=3, p=3)
    assert PreviewFullInformation(S, m, nu, 5).limit() == 0.0


def test_wafer_preview_meets_its_limit_in_one_level(preview20):
    """On the wafer stage the 4 actuators cannot follow the reference everywhere at one
    frequency: the optimum is the pointwise bound whatever the preview (measured:
    2.9244198665 against the augmented solve's 2.9244198724, the certificate's 2e-9
    slack). The first level, just above the bound, is achieved and closes the bracket."""
    pf, _ = preview20
    lim = pf.limit()
    Q, gamma, lower, levels = pf.solve()
    assert levels == 1 and pf.bracket_closed
    assert lower == lim and 0.0 <= gamma / lim - 1.0 <= 1e-8
