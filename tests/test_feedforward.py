"""Preview plant, feedforward design and the wafer-stage simulation (issues 6 and 7)."""

from __future__ import annotations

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
    from spatial_hinf.plant import _rigid_feedback

    N, M = coprime_factors(G, _rigid_feedback(model, G))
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


@pytest.mark.parametrize("kw, match", [
    (dict(tau=-1), "tau"), (dict(tau=1), "tau"), (dict(Lt=np.eye(8)), "Lt"),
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


@pytest.mark.slow
def test_global_design_certified_on_truth_model(ws, model):
    """Issue 6: default global design is certified, tracks at DC and does not drift."""
    from spatial_hinf import design_global_feedforward

    d = design_global_feedforward(model, lambda xy: ws.truth_shapes(xy, 9), ws.wafer)
    assert d.certificate.ok and d.certificate.stable
    assert d.dc_error < 1e-4
    r = np.ones(30000)  # 3 s step
    u = d.apply(r)
    G = design_model(model, Ts, cancel_sampling_zeros=False)
    from spatial_hinf.feedforward import _dlsim

    eta = _dlsim(G, u)
    assert abs(eta[-1, 0] - 1.0) < 1e-6
