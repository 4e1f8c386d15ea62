"""Trajectory-aware feedforward: a convex program on the design model, checked."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from spatial_hinf import InputError, WaferStage, design_global_feedforward
from spatial_hinf.lti import dlsim
from spatial_hinf.simulation import point_of_interest, point_to_point, simulate
from spatial_hinf.trajectory import design_trajectory_feedforward, upper_residual_field

Ts = 1e-4


@pytest.fixture(scope="module")
def exact():
    # a truth with exactly the design model's 6 flexible modes: claims must hold on it
    ws = WaferStage(n_truth_flex=6)
    ref = point_to_point(stroke=2e-4, t_start=0.002, duration=0.03, Ts=Ts)
    rho = point_of_interest(ref.t, ws.wafer_center, ws.wafer_radius, period=0.02)
    model = ws.truth_model(sensor_xy=ws.local_sensor_xy, actuator_xy=ws.local_actuator_xy)
    return ws, ref, rho, model, ws.truth_shapes


def test_claims_hold_on_an_exact_truth(exact):
    ws, ref, rho, model, shapes = exact
    tr = design_trajectory_feedforward(model, shapes, ref, rho, domain=ws.wafer,
                                       force_limit=20.0)
    assert tr.status == "Solved"
    assert tr.peak_force <= 20.0 * (1 + 1e-6)
    assert tr.check_residual <= 1e-12
    sim = simulate(tr, ws, ref, rho)
    assert sim.metrics["peak_ez"] <= tr.predicted_peak_ez + 1e-12
    assert np.isclose(sim.metrics["rms_wafer"], tr.predicted_rms_wafer, rtol=1e-4)
    # the point is held far better than by the global design on the same truth
    glob = design_global_feedforward(model, shapes, ws.wafer)
    assert sim.metrics["peak_ez"] <= 1e-2 * simulate(glob, ws, ref, rho).metrics["peak_ez"]


def test_point_optimum_beats_any_feasible_forces(exact):
    ws, ref, rho, model, shapes = exact
    glob = design_global_feedforward(model, shapes, ws.wafer)
    u = glob.apply(ref.r)
    tr = design_trajectory_feedforward(model, shapes, ref, rho, domain=ws.wafer,
                                       force_limit=1.01 * np.abs(u).max(), wafer_weight=0.0)
    eta = dlsim(model.discretize(Ts, outputs="modal"), u)
    peak_glob = np.abs(ref.r - np.sum(shapes(rho) * eta, axis=1)).max()
    assert tr.predicted_peak_ez <= peak_glob * (1 + 1e-6)


def test_residual_field_enters_the_prediction(exact):
    ws, ref, rho, model, shapes = exact
    D = 1e-9 * np.ones((len(rho), 4))
    tr = design_trajectory_feedforward(model, shapes, ref, rho, domain=ws.wafer,
                                       residual=lambda xy: D[:len(xy)], force_rate=1e-3)
    # the check simulates the static term independently of the program
    assert tr.check_residual <= 1e-12
    assert tr.settings["residual"] and tr.settings["force_rate"] == 1e-3


def test_bad_input(exact):
    ws, ref, rho, model, shapes = exact
    kw = {"domain": ws.wafer}
    with pytest.raises(InputError, match="force_limit: expected a finite positive"):
        design_trajectory_feedforward(model, shapes, ref, rho, force_limit=0.0, **kw)
    with pytest.raises(InputError, match="wafer_weight: expected a finite non-negative"):
        design_trajectory_feedforward(model, shapes, ref, rho, wafer_weight=-1.0, **kw)
    with pytest.raises(InputError, match=r"rho: expected shape \(300, 2\)"):
        design_trajectory_feedforward(model, shapes, ref, rho[:5], **kw)
    with pytest.raises(InputError, match="model: expected a ModalModel"):
        design_trajectory_feedforward("model", shapes, ref, rho, **kw)
    with pytest.raises(InputError, match="fit: expected a ModalFit with an upper residual"):
        upper_residual_field(SimpleNamespace(residual=None))


def test_upper_residual_field_completes_the_static_compliance(exact):
    ws = exact[0]
    from spatial_hinf.spatial import Rectangle

    xy = ws.ident_sensor_xy
    # an affine compliance per actuator, split between the constant residual and one
    # pseudo-mode's static part A_u / omega_u^2: the completion reproduces it everywhere
    coef = np.array([[1.0, 2.0, -1.0, 0.5], [0.3, -0.2, 0.1, 0.0], [-0.4, 0.1, 0.2, 0.3]])
    D = 1e-9 * np.column_stack([np.ones(len(xy)), xy]) @ coef
    wu = 2 * np.pi * 2300.0
    fit = SimpleNamespace(residual=0.5 * D, upper_modes=np.array([[2300.0, 0.01]]),
                          upper_residues=(0.5 * D * wu ** 2)[None],
                          model=SimpleNamespace(sensor_xy=xy))
    field = upper_residual_field(fit, range(4), domain=Rectangle(0.0, 0.0, ws.lx, ws.ly))
    pts = ws.wafer.quadrature("gauss", 6)[0]
    want = 1e-9 * np.column_stack([np.ones(len(pts)), pts]) @ coef
    np.testing.assert_allclose(field(pts), want, rtol=1e-6, atol=1e-15)
