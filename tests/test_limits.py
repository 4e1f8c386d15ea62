"""Performance limits on the truth: lower bounds of every design, reproduced by simulation."""

from __future__ import annotations

import numpy as np
import pytest

from spatial_hinf import InputError, WaferStage, design_global_feedforward
from spatial_hinf.limits import ForceSequence, performance_limit
from spatial_hinf.simulation import (
    RigidBodyFeedforward,
    feedback_controller,
    point_of_interest,
    point_to_point,
    simulate,
)

Ts = 1e-4


@pytest.fixture(scope="module")
def ws():
    return WaferStage()


@pytest.fixture(scope="module")
def case(ws):
    # a short move (17.5 ms, 300 samples) keeps the programs small
    ref = point_to_point(stroke=2e-4, t_start=0.002, duration=0.03, Ts=Ts)
    rho = point_of_interest(ref.t, ws.wafer_center, ws.wafer_radius, period=0.02)
    model = ws.model(6).select(inputs=range(4))
    glob = design_global_feedforward(model, lambda xy: ws.truth_shapes(xy, 9), ws.wafer)
    sims = [simulate(d, ws, ref, rho) for d in (glob, RigidBodyFeedforward(model, Ts))]
    return ref, rho, model, sims


@pytest.fixture(scope="module")
def limits(ws, case):
    ref, rho, _, _ = case
    return {c: performance_limit(ws, ref, rho, criterion=c)
            for c in ("peak_ez", "peak_wafer_rms", "rms_wafer")}


def test_limits_bound_every_design(limits, case):
    _, _, _, sims = case
    for s in sims:
        assert limits["peak_ez"].value <= s.metrics["peak_ez"] * (1 + 1e-5) + 1e-15
        assert limits["peak_wafer_rms"].value <= s.metrics["peak_wafer_rms"] * (1 + 1e-5)
        assert limits["rms_wafer"].value <= s.metrics["rms_wafer"] * (1 + 1e-5)
    # each limit is the best of its own criterion among the three optima
    for c, lim in limits.items():
        for other in limits.values():
            fig = other.achieved if other.criterion == c else other.metrics[c]
            assert lim.value <= fig * (1 + 1e-5) + 1e-15


def test_optimal_forces_reproduce_the_claim(limits):
    for lim in limits.values():
        assert lim.status == "Solved"
        # the independent simulation of the forces gives the claimed errors
        assert lim.residual <= 1e-4 * lim.value + 1e-14
        assert lim.achieved <= lim.value * (1 + 1e-4) + 1e-14
        # the dual objective certifies the optimum from below
        assert lim.dual_value <= lim.value * (1 + 1e-5) + 1e-15
    # a peak limit's claim is its error history's peak
    lim = limits["peak_wafer_rms"]
    assert np.isclose(lim.rms_wafer.max(), lim.value, rtol=1e-5)


def test_force_limit_is_respected_and_costs(ws, case, limits):
    ref, rho, _, _ = case
    free = limits["rms_wafer"]
    bound = 0.9 * np.abs(free.u).max()
    lim = performance_limit(ws, ref, rho, criterion="rms_wafer", force_limit=bound)
    assert np.abs(lim.u).max() <= bound * (1 + 1e-5)
    # a tighter feasible set cannot lower the minimum
    assert lim.value >= free.value * (1 - 1e-6)


def test_feedback_loop_reaches_the_same_forces(ws, case):
    ref, rho, model, _ = case
    fb = feedback_controller(model, ws.local_sensor_xy, Ts)
    pred = model.select(outputs=range(4))  # the design model on the local sensors
    lim = performance_limit(ws, ref, rho, criterion="rms_wafer", feedback=fb, predictor=pred)
    assert lim.u_ff is not None
    sim = simulate(ForceSequence(lim.u_ff, Ts), ws, ref, rho, feedback=fb, predictor=pred)
    np.testing.assert_allclose(sim.u, lim.u, atol=1e-6 * np.abs(lim.u).max())
    assert lim.residual <= 1e-4 * lim.value


def test_horizon_gives_a_lower_bound(ws, case, limits):
    ref, rho, _, _ = case
    short = performance_limit(ws, ref, rho, criterion="rms_wafer", horizon=0.012)
    assert short.u.shape[0] == 120
    assert short.value <= limits["rms_wafer"].value * (1 + 1e-5)


def test_bad_input(ws, case):
    ref, rho, model, _ = case
    with pytest.raises(InputError, match="criterion: expected one of"):
        performance_limit(ws, ref, rho, criterion="peak")
    with pytest.raises(InputError, match="force_limit: expected a finite positive"):
        performance_limit(ws, ref, rho, force_limit=-1.0)
    with pytest.raises(InputError, match=r"rho: expected shape \(300, 2\)"):
        performance_limit(ws, ref, rho[:10])
    with pytest.raises(InputError, match="feedback/predictor: expected both or neither"):
        performance_limit(ws, ref, rho, feedback=feedback_controller(model, ws.local_sensor_xy,
                                                                     Ts))
    with pytest.raises(InputError, match="horizon: expected at least 3 samples"):
        performance_limit(ws, ref, rho, horizon=1e-4)
    with pytest.raises(InputError, match="r: expected a reference of 300 samples"):
        ForceSequence(np.zeros((300, 4)), Ts).apply(np.zeros(10))


def test_control_layouts(ws):
    from spatial_hinf.simulation import control_layout

    for n in (4, 6, 8):
        lay = control_layout(ws, n)
        assert lay["actuator_xy"].shape == lay["sensor_xy"].shape == (n, 2)
        assert len(set(lay["outputs"])) == n  # distinct sensors
        np.testing.assert_array_equal(lay["sensor_xy"][:4], ws.local_sensor_xy)
        # each extra sensor is the nearest identification sensor not used before it
        for j in range(4, n):
            d = np.linalg.norm(ws.ident_sensor_xy - lay["actuator_xy"][j], axis=1)
            d[lay["outputs"][:j]] = np.inf
            assert lay["outputs"][j] == int(d.argmin())
    with pytest.raises(InputError, match="n_actuators: expected 4, 6 or 8"):
        control_layout(ws, 5)


def test_cli_rejects_other_actuator_counts(capsys):
    from spatial_hinf.cli import main

    with pytest.raises(SystemExit):
        main(["demo", "--actuators", "5"])
    assert "invalid choice: 5" in capsys.readouterr().err
