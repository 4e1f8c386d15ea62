"""Preview plant, feedforward design and the wafer-stage simulation (issues 6 and 7)."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from spatial_hinf import InputError, WaferStage
from spatial_hinf.plant import (
    coprime_factors,
    design_model,
    lowpass2,
    preview_plant,
    reference_weight,
    relative_degree,
)
from spatial_hinf.simulation import (
    RigidBodyFeedforward,
    feedback_controller,
    physical_floor,
    point_of_interest,
    point_to_point,
    simulate,
)

Ts = 1e-4


@pytest.fixture(scope="module")
def ws():
    return WaferStage()


@pytest.fixture(scope="module")
def model(ws):
    return ws.model(6).select(inputs=range(4))


def test_sampling_zero_cancellation_keeps_dc_and_removes_zero(model):
    """DESIGN.md section 7, trap 2: same DC gain per flexible mode, zero moved to z = 0."""
    G0 = design_model(model, Ts, cancel_sampling_zeros=False)
    G = design_model(model, Ts)
    for i in range(model.n_rigid, model.n_modes):
        idx = [i, model.n_modes + i]  # this mode's 2-state block
        g0 = control.ss(G0.A[np.ix_(idx, idx)], G0.B[idx, :1], G0.C[i:i + 1, idx], 0, Ts)
        g = control.ss(G.A[np.ix_(idx, idx)], G.B[idx, :1], G.C[i:i + 1, idx], 0, Ts)
        assert np.isclose(g(1.0), g0(1.0), rtol=1e-8)
        z0, z = control.zeros(g0), control.zeros(g)
        assert np.min(np.abs(z0 + 1)) < 0.05  # a sampling zero near -1 ...
        assert np.max(np.abs(z)) < 1e-6  # ... replaced by one at the origin
    assert np.array_equal(G.A, G0.A) and np.array_equal(G.B, G0.B)


def test_coprime_factors_reproduce_the_plant(model):
    G = design_model(model, Ts)
    from spatial_hinf.plant import rigid_feedback

    N, M = coprime_factors(G, rigid_feedback(model, G))
    assert np.max(np.abs(np.linalg.eigvals(N.A))) < 1
    z = np.exp(1j * 2 * np.pi * 37.0 * Ts)
    assert np.allclose(N(z) @ np.linalg.inv(M(z)), G(z), rtol=1e-8)
    with pytest.raises(InputError, match="stabilising"):
        coprime_factors(G, np.zeros((4, G.nstates)))


def test_preview_plant_structure(model):
    P = preview_plant(model, Lt=np.eye(9), W_r0=lowpass2(), W_e=np.eye(9), tau=5, Ts=Ts)
    assert P.nmeas == 1 and P.ncon == 4 and P.n_w == 1 and P.n_z == 9
    # y = w exactly (commuted weight, DESIGN.md section 7)
    assert np.array_equal(P.sys.D[-1], np.r_[1.0, np.zeros(4)])
    assert np.all(P.sys.C[-1] == 0)
    # the advanced control path is regular: D12 has full column rank
    assert np.linalg.matrix_rank(P.sys.D[:9, 1:]) == 4
    assert P.info["advance"] == relative_degree(P.info["N"] * control.append(
        *[control.sample_system(lowpass2(), Ts, "zoh")] * 4))


@pytest.mark.parametrize("tau", [0, 1])
def test_preview_plant_below_relative_degree(model, tau):
    """Issue 6, criterion 2: tau < r is no error -- the control path is advanced by
    tau only and keeps relative degree r - tau (D12 = 0, a singular problem)."""
    P = preview_plant(model, Lt=np.eye(9), W_r0=lowpass2(), W_e=np.eye(9), tau=tau, Ts=Ts)
    r = P.info["relative_degree"]
    assert r == 2 and P.info["advance"] == tau
    S = P.sys
    D12, C1, B2 = S.D[:9, 1:], S.C[:9], S.B[:, 1:]
    assert np.array_equal(D12, np.zeros_like(D12))
    # the first non-zero Markov parameter of the control path is C1 A^(r-tau-1) B2
    lead = C1 @ np.linalg.matrix_power(S.A, r - tau - 1) @ B2
    assert np.linalg.matrix_rank(lead) == 4
    if tau == 0:
        assert np.abs(C1 @ B2).max() <= 1e-12 * np.abs(lead).max()


@pytest.mark.parametrize("kw, match", [
    (dict(tau=-1), "tau"), (dict(tau=1.5), "tau"), (dict(tau=2.0), "tau"),
    (dict(tau=True), "tau"), (dict(Lt=np.eye(8)), "Lt"),
    (dict(W_r0=control.ss(control.tf([1.0], [1.0, -1.0]))), "stable"),
    (dict(W_r0=control.append(lowpass2(), lowpass2())), "SISO"),
    (dict(Ts=1e-3), "Nyquist"), (dict(ref_modes=(12,)), "ref_modes"),
])
def test_preview_plant_bad_input(model, kw, match):
    args = dict(Lt=np.eye(9), W_r0=lowpass2(), W_e=np.eye(9), tau=5, Ts=Ts)
    args.update(kw)
    with pytest.raises(InputError, match=match):
        preview_plant(model, **args)


def test_reference_weight_dc_gain():
    W = reference_weight(1000.0, 300.0, 0.3)
    assert np.isclose(abs(W(0)), 1e6, rtol=1e-9)
    with pytest.raises(InputError, match="f_low"):
        reference_weight(f_boost=1.0, f_low=2.0)


def test_point_to_point_bounds():
    ref = point_to_point(1e-3, 0.05, 5.0, 5e3, 1e7, Ts=Ts, duration=0.2)
    assert np.isclose(ref.r[-1], 1e-3, rtol=1e-9)
    assert np.max(np.abs(ref.v)) <= 0.05 * (1 + 1e-9)
    assert np.max(np.abs(ref.a)) <= 5.0 * 1.05


@pytest.mark.parametrize("kw, match", [(dict(stroke=0.0), "stroke"),
                                       (dict(velocity=-1.0), "velocity"),
                                       (dict(duration=0.01), "duration")])
def test_point_to_point_bad_input(kw, match):
    with pytest.raises(InputError, match=match):
        point_to_point(**kw)


def test_point_of_interest_must_stay_on_wafer(ws):
    t = np.linspace(0, 0.3, 100)
    xy = point_of_interest(t, ws.wafer_center, ws.wafer_radius, wafer=ws.wafer)
    assert np.all(ws.wafer.contains(xy))
    with pytest.raises(InputError, match="wafer"):
        point_of_interest(t, ws.wafer_center, ws.wafer_radius, amplitude=1.5)


def test_feedback_stabilises_truth_and_tau_horizon(ws, model):
    fb = feedback_controller(model, ws.local_sensor_xy, Ts)
    ref = point_to_point(Ts=Ts, duration=0.15)
    rho = point_of_interest(ref.t, ws.wafer_center, ws.wafer_radius)
    loc = RigidBodyFeedforward(model, Ts)
    sim = simulate(loc, ws, ref, rho, feedback=fb, predictor=model.select(outputs=range(4)))
    # rigid-body feedforward leaves a flexible error but no drift: error ends small
    assert sim.metrics["peak_ez"] > 0
    assert abs(sim.e_z[-1]) < 0.05 * sim.metrics["peak_ez"]
    floor = physical_floor(ws, ref, rho)
    assert 0 < floor["peak_ez"] < sim.metrics["peak_ez"]
    with pytest.raises(InputError, match="tau"):
        simulate(RigidBodyFeedforward(model, Ts, tau=10 ** 6), ws, ref, rho)


# ------------------------------------------------------------------ designs
@pytest.fixture(scope="module")
def truth_shapes(ws):
    return lambda xy: ws.truth_shapes(xy, 9)


@pytest.fixture(scope="module")
def global_design(ws, model, truth_shapes):
    from spatial_hinf import design_global_feedforward

    return design_global_feedforward(model, truth_shapes, ws.wafer)


def test_global_design_certified(global_design):
    """Issue 6, criterion 1: certified, K and G_eta K stable, dc_error < 1e-4."""
    d = global_design
    assert d.certificate.ok and d.certificate.stable
    assert d.certificate.norm == d.gamma
    assert np.max(np.abs(np.linalg.eigvals(d.K.A))) < 1
    assert d.dc_error < 1e-4
    assert d.method == "fast" and d.settings["iterations"] > 0


@pytest.mark.parametrize("paper", [False, True], ids=["default", "paper"])
def test_lmi_riccati_fast_agree(ws, model, truth_shapes, global_design, paper):
    """Issue 6, criterion 1: lmi, riccati and fast agree on gamma within 1e-4, each
    certified with K stable."""
    from spatial_hinf import design_global_feedforward

    kw = {"paper_weights": True} if paper else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the paper weights' dc_error
        designs = {m: (global_design if m == "fast" and not paper else
                       design_global_feedforward(model, truth_shapes, ws.wafer, method=m, **kw))
                   for m in ("fast", "riccati", "lmi")}
    ref = designs["fast"].gamma
    for m, d in designs.items():
        assert d.method == m
        assert d.certificate.ok and d.certificate.stable
        assert np.max(np.abs(np.linalg.eigvals(d.K.A))) < 1
        assert d.gamma == pytest.approx(ref, rel=1e-4), m
    # (the LMI's status is "feasible": no exact Riccati test rejects a level within 1e-3
    # of this plant's optimum, so nothing proves the SDP's optimum; see
    # test_synthesis_feedforward_plant.test_lmi_matches_full_information)
    if paper:
        assert all(d.dc_error > 1e-2 for d in designs.values())
    else:
        assert all(d.dc_error < 1e-4 for d in designs.values())


def test_three_feedbacks_same_gamma(ws, model, truth_shapes, global_design):
    """Issue 6, criterion 3: the coprime factorisation is exact -- gamma does not depend on F."""
    from spatial_hinf import design_global_feedforward
    from spatial_hinf.plant import rigid_feedback

    G = design_model(model, Ts)
    for bw in (10.0, 80.0):
        d = design_global_feedforward(model, truth_shapes, ws.wafer,
                                      F=rigid_feedback(model, G, bandwidth_hz=bw))
        assert d.gamma == pytest.approx(global_design.gamma, rel=1e-6)


def test_step_response_no_drift(model, global_design):
    """Issue 6, criterion 1: a 3 s step through apply() keeps the heave error < 1e-6."""
    from spatial_hinf.lti import dlsim

    u = global_design.apply(np.ones(30000))
    eta = dlsim(design_model(model, Ts, cancel_sampling_zeros=False), u)
    assert abs(eta[-1, 0] - 1.0) < 1e-6
    assert np.max(np.abs(eta[-5000:, 0] - 1.0)) < 1e-6


def test_save_load_roundtrip(tmp_path, global_design):
    from spatial_hinf import load_design

    path = global_design.save(tmp_path / "ff")
    back = load_design(path)
    assert back.gamma == pytest.approx(global_design.gamma, rel=1e-9)
    r = np.linspace(0, 1, 500)
    assert np.allclose(back.apply(r), global_design.apply(r))
    # a tampered controller does not load (its digest; tests/test_design_file.py has one
    # test per stored field and one for a forgery that the certificate catches)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["Q_D"] = arrays["Q_D"] * 1.5
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(InputError, match="array 'Q_D' does not match its digest"):
        load_design(tmp_path / "bad.npz")


def test_paper_weights_show_large_dc_error(ws, model, truth_shapes):
    """Issue 6, criterion 1 / DESIGN.md trap 4: the literal f_1 accepts a large DC error."""
    from spatial_hinf import design_global_feedforward

    with pytest.warns(RuntimeWarning, match="W_r0"):
        d = design_global_feedforward(model, truth_shapes, ws.wafer, paper_weights=True)
    assert d.certificate.ok
    assert d.dc_error > 1e-2


def _fr(sys, z):
    """Frequency response by a direct solve (python-control's evaluator was off by
    up to 100 % on these controllers, whose gains span 1e6)."""
    a, b, c, d = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    return c @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b) + d


def test_local_design_exact_at_points_global_better_on_wafer(ws, model, truth_shapes,
                                                            global_design):
    """Issue 6, criterion 4: each design wins its own objective (frequency-domain check)."""
    from spatial_hinf import design_local_feedforward, spatial_factor, spatial_gram

    loc = design_local_feedforward(model, ws.local_sensor_xy)
    assert loc.certificate.ok
    Lt = spatial_factor(spatial_gram(truth_shapes, ws.wafer, quadrature="trapezoid"))
    Lbar = model.L_hat[:4]
    from spatial_hinf.plant import rigid_feedback

    G = design_model(model, Ts)
    N, _ = coprime_factors(G, rigid_feedback(model, G))
    E0 = np.zeros((9, 1))
    E0[0] = 1.0
    from spatial_hinf import default_reference_weight
    from spatial_hinf.feedforward import _paper_We

    f = np.linspace(1.0, 2000.0, 200)
    wr = np.abs(default_reference_weight()(2j * np.pi * f))  # the objectives' reference weight
    We = _paper_We(9)
    worse_local, worse_wafer = [], []
    for d in (global_design, loc):
        el, ew = [], []
        for fk, wk in zip(f, wr, strict=True):
            z = np.exp(2j * np.pi * fk * Ts)
            # evaluate the cascade factor by factor (K's product realisation carries
            # Q' ~ 1e6 times b^-1 ~ 1e-6 and cannot be evaluated accurately, trap 6)
            k = _fr(d.Q, z)
            if d.prefilter is not None:
                k = k @ _fr(d.prefilter, z)
            e = z ** -d.tau * E0 - _fr(N, z) @ k @ d.input_map  # G K = N Q, per unit r
            el.append(wk * np.linalg.norm(Lbar @ e))  # local objective (W_e = I_4)
            ew.append(wk * np.linalg.norm(We @ Lt @ e))  # global objective
        worse_local.append(max(el))
        worse_wafer.append(max(ew))
    assert worse_local[1] < worse_local[0]  # local design: smaller error at the 4 points
    assert worse_wafer[0] < worse_wafer[1]  # global design: smaller spatial error


#: Issue 6, criterion 2: gamma may rise with tau by at most this relative amount
#: (for tau >= 2 the optimum is pinned at 2.92441987240 and the computed values
#: scatter by ~1e-14; for tau < 2 the steps are ~10 %).
TAU_RTOL = 1e-9


def _non_increasing(g):
    return all(b <= a * (1 + TAU_RTOL) for a, b in zip(g, g[1:], strict=False))


def test_gamma_non_increasing_in_tau(ws, model, truth_shapes):
    """Issue 6, criterion 2 (fast subset; tau = 0..50 in the slow variant).

    tau below the relative degree r = 2 of the control path is a singular problem
    (D12 = 0), solved regularised and certified; tau = 2 = r, once BLAS-build
    dependent (the state scaling ignored B and C), gives the tau >= 3 optimum.
    """
    from spatial_hinf import design_global_feedforward

    taus = (0, 1, 2, 3, 5, 8)
    ds = [design_global_feedforward(model, truth_shapes, ws.wafer, tau=t) for t in taus]
    g = [d.gamma for d in ds]
    assert _non_increasing(g), dict(zip(taus, g, strict=True))
    assert g[0] > g[1] > g[2]  # less preview than the plant's delay costs
    assert g[2] == pytest.approx(g[4], rel=1e-9)  # tau = r reaches the tau = 5 optimum
    for d in ds:
        assert d.certificate.ok and d.dc_error < 1e-4
        assert np.max(np.abs(np.linalg.eigvals(d.K.A))) < 1
    assert [d.status for d in ds[:2]] == ["converged_regularised"] * 2
    assert ds[0].settings["regularisation"] > 0 and "regularisation" not in ds[2].settings


def test_tau_equal_relative_degree_is_robust(ws, model, truth_shapes, global_design):
    """tau = r = 2: the fast path's optimum survives 1e-13 relative perturbations of
    the plant (what a different BLAS build does to it) and matches tau = 5."""
    from spatial_hinf import spatial_factor, spatial_gram
    from spatial_hinf.feedforward import _paper_We, _weights
    from spatial_hinf.lti import make_ss
    from spatial_hinf.plant import GeneralizedPlant, rigid_feedback, tracking_plant
    from spatial_hinf.synthesis.full_information import FullInformation

    Lt = spatial_factor(spatial_gram(truth_shapes, ws.wafer, quadrature="trapezoid"))
    G = design_model(model, Ts)
    N, _ = coprime_factors(G, rigid_feedback(model, G))
    Wf, Wu, _ = _weights(None, False, Ts)
    P = tracking_plant(N, Lt, Lt[:, :1], W_f=Wf, W_e=_paper_We(9), tau=2, W_u=Wu)
    rng = np.random.default_rng(1)
    S = P.sys
    for _ in range(2):
        A, B, C = (np.asarray(m) * (1 + 1e-13 * rng.standard_normal(np.shape(m)))
                   for m in (S.A, S.B, S.C))
        Pp = GeneralizedPlant(make_ss(A, B, C, np.asarray(S.D), Ts), P.nmeas, P.ncon)
        _, g, _, _ = FullInformation(Pp.sys, Pp.nmeas, Pp.ncon).solve()
        assert g == pytest.approx(global_design.gamma, rel=1e-9)


def test_local_design_below_relative_degree(ws, model):
    """tau < r for the square local problem (4 sensors, 4 actuators): no exact inversion,
    certified all the same. tau = 0 cannot track (gamma ~0.17); at tau = 1 the reference
    weight's own delay (f_1 is strictly proper) makes tracking exact again (gamma at
    rounding level, found by the regularised bisection); tau = r inverts exactly."""
    from spatial_hinf import design_local_feedforward

    ds = [design_local_feedforward(model, ws.local_sensor_xy, tau=t) for t in (0, 1, 2)]
    assert all(d.certificate.ok for d in ds)
    assert ds[0].gamma > 1e-2 and ds[1].gamma < 1e-6 and ds[2].gamma < 1e-6
    assert ds[2].settings["iterations"] == 1  # the exact-inversion path


@pytest.mark.slow
def test_gamma_non_increasing_in_tau_full(ws, model, truth_shapes):
    """Issue 6, criterion 2: tau = 0..50, non-increasing up to TAU_RTOL."""
    from spatial_hinf import design_global_feedforward, spatial_factor, spatial_gram

    Lt = spatial_factor(spatial_gram(truth_shapes, ws.wafer, quadrature="trapezoid"))
    g = []
    for t in range(51):
        d = design_global_feedforward(model, truth_shapes, ws.wafer, tau=t, Lt=Lt)
        assert d.certificate.ok
        g.append(d.gamma)
    assert _non_increasing(g), dict(enumerate(g))


@pytest.fixture(scope="module")
def global_design_8(ws, truth_shapes):
    from spatial_hinf import design_global_feedforward

    return design_global_feedforward(ws.model(6), truth_shapes, ws.wafer)


def test_global_design_all_8_actuators(global_design, global_design_8):
    """All 8 actuators (9 modes, over-actuated): certified, and no worse than the
    4-actuator design (a special case). The fast path used to reject every level ("X not
    psd": ``X ~ 1e-6`` on the boost state whose open-loop cost is 5e10, computed to
    ``eps * 5e10``). Measured: 2.2826794818e-05 (the two-Riccati strategy of
    ``hinfsyn`` 2.2826794818e-05; ``sigma_min(R[1:]) = 3.6e-4``, heave is nearly reachable
    without exciting the other 8 modes), against 2.9244198724."""
    from spatial_hinf import hinfsyn

    d8, d4 = global_design_8, global_design
    assert d8.plant.ncon == 8 and d4.plant.ncon == 4
    assert d8.certificate.ok and d8.certificate.stable
    # honest status: the dense search rejects no level below the result here, and the
    # pointwise bound (2.2825339e-05) lies 6.4e-5 below it: certified, not proven optimal
    lower = d8.settings["gamma_lower"]
    assert lower <= d8.gamma
    assert d8.status == ("converged" if lower >= d8.gamma * (1 - 1e-6) else "feasible")
    assert np.max(np.abs(np.linalg.eigvals(d8.K.A))) < 1
    assert d8.gamma <= d4.gamma * (1 + 1e-6)
    assert d8.gamma < 1e-4
    assert d8.dc_error < 1e-4
    # independent engine on the same plant: discrete FI + full-control Riccati, verified
    P = d8.plant
    od = hinfsyn(P.sys, P.nmeas, P.ncon, method="riccati", gamma_tol=1e-6)
    assert od.gamma == pytest.approx(d8.gamma, rel=1e-4)


@pytest.mark.parametrize("tau", [20, 100])
def test_global_design_all_8_actuators_longer_preview_never_worse(ws, truth_shapes,
                                                                   global_design_8, tau):
    """More preview can only help: certified, converged and at most the tau = 5 optimum.
    On this plant the structured level test rejects levels its controllers achieve
    (rounding: ||P11|| = 1e7 against an optimum of 2.3e-5); such a contradiction must
    send the design to the augmented solve, not close the bracket above the optimum
    (measured before that rule, at tau = 20: 4.374e-05 reported as converged)."""
    from spatial_hinf import design_global_feedforward

    d = design_global_feedforward(ws.model(6), truth_shapes, ws.wafer, tau=tau)
    assert d.certificate.ok and d.status == "converged"
    assert d.gamma <= global_design_8.gamma * (1 + 1e-9)


def test_global_design_all_8_actuators_riccati(ws, truth_shapes, global_design_8):
    """Through ``hinfsyn``: its certificate used the full 82-state loop, whose rounding
    noise (1.2e-4, ~1e-11 ||P11|| = 5e6) exceeds the optimum 2.28e-5, so the verified
    discrete Riccati controller was refused and a regularised fallback returned 1.04e6.
    The plant-copy controller now certifies on its own loop in the coordinates (x^, e),
    free of that rounding (measured 2.2826794817e-05 against the fast path's
    2.2826794818e-05)."""
    from spatial_hinf import design_global_feedforward

    d = design_global_feedforward(ws.model(6), truth_shapes, ws.wafer, method="riccati")
    assert d.certificate.ok and d.status == "converged"
    assert d.gamma == pytest.approx(global_design_8.gamma, rel=1e-4)
    assert d.dc_error < 1e-4
