"""The wafer-stage benchmark meets the specification of issue 2."""

from __future__ import annotations

import numpy as np
import pytest

from spatial_hinf import FrequencyResponse, InputError, WaferStage


@pytest.fixture(scope="module")
def ws():
    return WaferStage()


def test_mode_placement(ws):
    f = ws.plate.omega(ws.n_truth_modes)[3:] / (2 * np.pi)
    assert 300 < f[0] < 800
    assert f[5] < 2500
    assert np.min(np.diff(f[:6]) / f[:5]) > 0.03
    assert ws.n_truth_modes >= 23
    z = ws.zeta[3:]
    assert np.all((z >= 0.005) & (z <= 0.02))


def test_layouts(ws):
    assert ws.local_sensor_xy.shape == (4, 2) and ws.local_actuator_xy.shape == (4, 2)
    assert ws.ident_sensor_xy.shape[0] >= 29 and ws.ident_actuator_xy.shape[0] >= 8
    assert np.array_equal(ws.ident_sensor_xy[:4], ws.local_sensor_xy)
    assert np.array_equal(ws.ident_actuator_xy[:4], ws.local_actuator_xy)
    # local points near the corners, outside the wafer
    d = np.linalg.norm(ws.local_sensor_xy - np.array(ws.wafer_center), axis=1)
    assert np.all(d > ws.wafer_radius)


def test_model_truncation_and_select(ws):
    m = ws.model(6)
    assert m.n_modes == 9 and m.n_rigid == 3
    assert m.n_outputs == ws.ident_sensor_xy.shape[0]
    c = m.select(inputs=range(4))
    assert c.n_inputs == 4
    assert np.array_equal(c.actuator_xy, ws.local_actuator_xy)
    # rigid shapes exactly 1, x - xc, y - yc
    xy = ws.ident_sensor_xy
    assert np.allclose(m.L_hat[:, 0], 1.0)
    assert np.allclose(m.L_hat[:, 1:3], xy - ws.center)


def test_truth_shapes_consistent_with_model(ws):
    m = ws.model(6)
    assert np.allclose(ws.truth_shapes(ws.ident_sensor_xy, 9), m.L_hat)


def test_measure_frf(ws):
    frf = ws.measure_frf(noise=0.01, seed=1)
    assert isinstance(frf, FrequencyResponse)
    assert frf.freq[0] == 1.0 and frf.freq.size >= 2000
    f6 = ws.mode_table()[8]["freq_hz"]
    assert 1.1 * f6 < frf.freq[-1] < ws.truth_model().freq_hz[9]
    truth = ws.truth_model().frf(frf.freq)
    rel = np.abs(frf.H - truth) / np.sqrt(frf.variance)
    assert 0.8 < np.sqrt(np.mean(rel ** 2)) < 1.2  # noise has the advertised variance
    again = ws.measure_frf(noise=0.01, seed=1)
    assert np.array_equal(again.H, frf.H)  # seeded


def test_viscous_truth(ws):
    v = WaferStage(damping_coupling=0.3)
    D = v.damping_matrix
    assert np.linalg.eigvalsh(D[3:, 3:]).min() > 0
    assert np.abs(D[3:, 3:] - np.diag(np.diag(D[3:, 3:]))).max() > 0
    assert v.model(6).D_m is not None


@pytest.mark.parametrize("kw, match", [
    (dict(wafer_radius=0.5), "wafer"), (dict(n_truth_flex=3), "n_truth_flex"),
    (dict(damping_coupling=1.5), "damping_coupling"), (dict(zeta_range=(0.1, 0.01)), "zeta"),
])
def test_bad_configuration(kw, match):
    with pytest.raises(InputError, match=match):
        WaferStage(**kw)


def test_bad_measurement_options(ws):
    with pytest.raises(InputError, match="noise"):
        ws.measure_frf(noise=-1)
    with pytest.raises(InputError, match="n_flex"):
        ws.model(n_flex=99)
