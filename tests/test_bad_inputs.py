"""Bad inputs of issue 15's list: each is the library's InputError naming the argument."""

from __future__ import annotations

import numpy as np
import pytest

from spatial_hinf import (
    FrequencyResponse,
    InputError,
    Rectangle,
    WaferStage,
    fit_modal,
    spatial_gram,
)
from spatial_hinf.spatial import MAX_QUAD_POINTS


@pytest.fixture(scope="module")
def ws():
    return WaferStage()


def _frf(ws, sensor_xy):
    truth = ws.truth_model(sensor_xy=sensor_xy, n_modes=5)
    f = np.linspace(10.0, 800.0, 200)
    return FrequencyResponse(f, truth.frf(f), output_xy=sensor_xy, input_xy=truth.actuator_xy)


@pytest.mark.parametrize("layout", ["point", "line"])
def test_fit_modal_refuses_unresolvable_rigid_shapes(ws, layout):
    """All sensors at one point, or on one line, cannot resolve heave and two tilts."""
    if layout == "point":
        xy = np.tile([[0.1, 0.2]], (6, 1))
        rank = 1
    else:
        t = np.linspace(0.0, 1.0, 6)[:, None]
        xy = np.array([0.05, 0.05]) + t * np.array([0.3, 0.2])
        rank = 2
    with pytest.raises(InputError, match=rf"frf.output_xy: expected sensor positions that "
                                         rf"resolve the 3 affine .* rank {rank} on 6 sensor"):
        fit_modal(_frf(ws, xy), n_flex=2)
    # one rigid mode (heave) is resolved by any layout: no refusal from the geometry
    fit = fit_modal(_frf(ws, xy), n_flex=0, n_rigid=1, residual="constant")
    assert np.all(np.isfinite(fit.model.R))


def test_frequency_response_needs_outputs_and_inputs():
    f = np.array([1.0, 2.0])
    for shape in ((2, 0, 3), (2, 3, 0)):
        with pytest.raises(InputError, match=r"H: expected at least one output and one input"):
            FrequencyResponse(f, np.zeros(shape))


def test_frequency_response_load_names_the_file(tmp_path):
    frf = FrequencyResponse([1.0, 2.0], np.ones((2, 1, 1)))
    p = frf.save(tmp_path / "frf")
    back = FrequencyResponse.load(p)
    assert np.array_equal(back.H, frf.H)
    raw = p.read_bytes()
    (tmp_path / "t.npz").write_bytes(raw[:len(raw) // 2])
    with pytest.raises(InputError, match=r"path: expected an \.npz .*t\.npz.*cannot be read"):
        FrequencyResponse.load(tmp_path / "t.npz")
    np.save(tmp_path / "a.npy", np.zeros(2))
    with pytest.raises(InputError, match=r"a\.npy', a single \.npy array"):
        FrequencyResponse.load(tmp_path / "a.npy")
    np.savez(tmp_path / "k.npz", x=np.zeros(2))
    with pytest.raises(InputError, match=r"k\.npz with keys \['x'\]"):
        FrequencyResponse.load(tmp_path / "k.npz")
    np.savez(tmp_path / "v.npz", freq=[2.0, 1.0], H=np.ones((2, 1, 1)))
    with pytest.raises(InputError, match=r"v\.npz whose freq: expected strictly increasing"):
        FrequencyResponse.load(tmp_path / "v.npz")
    with pytest.raises(InputError, match="path: expected a file name"):
        frf.save("")


def test_spatial_gram_bounds_the_quadrature():
    dom = Rectangle(0.0, 0.0, 1.0, 1.0)
    with pytest.raises(InputError, match=rf"n: expected at most MAX_QUAD_POINTS = "
                                         rf"{MAX_QUAD_POINTS}.* 20000 x 20000"):
        spatial_gram(lambda xy: np.ones((len(xy), 1)), dom, n=20000)
