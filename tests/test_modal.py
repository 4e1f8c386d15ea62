"""ModalModel and FrequencyResponse: consistency, round trips and bad input."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spatial_hinf import FrequencyResponse, InputError, ModalModel


def _model(viscous: bool = False, seed: int = 0, n_rigid: int = 2, n_flex: int = 3,
           n_u: int = 2, n_s: int = 4) -> ModalModel:
    rng = np.random.default_rng(seed)
    n = n_rigid + n_flex
    omega = np.concatenate([np.zeros(n_rigid), np.sort(rng.uniform(100, 1000, n_flex))])
    R = rng.standard_normal((n, n_u))
    L = rng.standard_normal((n_s, n))
    zeta = np.concatenate([np.zeros(n_rigid), rng.uniform(0.005, 0.02, n_flex)])
    if not viscous:
        return ModalModel(omega, R, L, zeta=zeta, n_rigid=n_rigid)
    D = np.diag(2 * zeta * omega)
    G = rng.standard_normal((n_flex, n_flex)) * 0.2
    D[n_rigid:, n_rigid:] += np.sqrt(D[n_rigid:, n_rigid:]) @ (G + G.T) @ np.sqrt(
        D[n_rigid:, n_rigid:]) * 0.3
    D = 0.5 * (D + D.T)
    assert np.linalg.eigvalsh(D).min() >= -1e-12
    return ModalModel(omega, R, L, D_m=D, n_rigid=n_rigid)


@pytest.mark.parametrize("viscous", [False, True])
def test_frf_matches_statespace(viscous):
    """Issue 2, criterion 3: frf == response of to_statespace to 1e-10 relative."""
    m = _model(viscous)
    f = np.logspace(0, 3.5, 300)
    H = m.frf(f)
    G = m.to_statespace()
    n = G.nstates
    Hs = np.array([G.C @ np.linalg.solve(2j * np.pi * fk * np.eye(n) - G.A, G.B) for fk in f])
    # python-control's own evaluator is less accurate near lightly damped poles
    Hc = np.moveaxis(G(2j * np.pi * f, squeeze=False), -1, 0)
    assert np.max(np.linalg.norm(H - Hc, axis=(1, 2)) / np.linalg.norm(Hc, axis=(1, 2))) < 1e-8
    # relative to the size of the response at each frequency (entries near an
    # anti-resonance are tiny, so an entry-wise ratio only measures round-off there)
    rel = np.linalg.norm(H - Hs, axis=(1, 2)) / np.linalg.norm(Hs, axis=(1, 2))
    assert rel.max() < 1e-10


def test_modal_outputs_and_damping_matrix():
    m = _model()
    Gm = m.to_statespace("modal")
    assert Gm.noutputs == m.n_modes
    assert np.allclose(m.damping_matrix, np.diag(2 * m.zeta * m.omega))
    assert np.allclose(m.freq_hz, m.omega / 2 / np.pi)


@pytest.mark.parametrize("viscous", [False, True])
def test_zoh_matches_continuous_at_low_frequency(viscous):
    """Issue 2, criterion 3: ZOH equals the continuous model at DC and well below Nyquist."""
    m = _model(viscous, n_rigid=0)
    Ts = 1e-4
    Gd = m.discretize(Ts)
    assert Gd.dt == Ts
    # DC gain (no rigid modes so DC is finite)
    dc_c = m.to_statespace()(0)
    dc_d = Gd(1.0)
    assert np.allclose(dc_c, dc_d, rtol=1e-9)
    f = np.array([1.0, 10.0, 50.0])  # << Nyquist (5 kHz), well below the first mode
    Hc = m.frf(f)
    Hd = np.moveaxis(Gd(np.exp(2j * np.pi * f * Ts)), -1, 0)
    # ZOH = continuous response with a half-sample delay to first order
    assert np.max(np.abs(Hd - Hc) / np.abs(Hc)) < 2 * np.pi * f.max() * Ts
    # output map unchanged by ZOH (paper Sec. 4.1)
    assert np.array_equal(Gd.C, m.to_statespace().C)


def test_zoh_rigid_body_double_integrator():
    m = ModalModel([0.0], [[2.0]], [[1.0]], zeta=[0.0], n_rigid=1)
    Gd = m.discretize(0.01)
    # exact ZOH of 2/s^2: x1+ = x1 + T x2 + T^2 u, x2+ = x2 + 2 T u
    assert np.allclose(Gd.A, [[1, 0.01], [0, 1]])
    assert np.allclose(Gd.B.ravel(), [0.01 ** 2, 0.02])


def test_select_submodel():
    m = _model(n_u=3, n_s=5)
    s = m.select(inputs=[0, 2], outputs=range(3))
    f = np.array([50.0, 700.0])
    assert np.allclose(s.frf(f), m.frf(f)[:, :3][:, :, [0, 2]])
    with pytest.raises(InputError, match="inputs"):
        m.select(inputs=[3])


def test_frozen_and_readonly():
    m = _model()
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.omega = np.ones(5)
    with pytest.raises(ValueError):
        m.R[0, 0] = 1.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(omega=[0.0, 10.0], R=np.ones((3, 1)), L_hat=np.ones((1, 2)), zeta=[0, 0.1]), "R"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 3)), zeta=[0, 0.1]),
         "L_hat"),
        (dict(omega=[0.0, np.nan], R=np.ones((2, 1)), L_hat=np.ones((1, 2)), zeta=[0, 0.1]),
         "omega"),
        (dict(omega=[0.0, 10.0], R=[[1.0], [np.inf]], L_hat=np.ones((1, 2)), zeta=[0, 0.1]),
         "R"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2)), zeta=[0, -0.1]),
         "zeta"),
        (dict(omega=[1.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2)), zeta=[0, 0.1],
              n_rigid=1), "rigid"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2)), zeta=[0, 0.1],
              D_m=np.eye(2)), "both"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2))), "neither"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2)),
              D_m=[[0, 0], [0, -1.0]]), "D_m"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2)),
              D_m=[[0, 1.0], [0, 1.0]]), "symmetric"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2)), zeta=[0, 0.1],
              sensor_xy=np.ones((2, 2))), "sensor_xy"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2)), zeta=[0, 0.1],
              n_rigid=3), "n_rigid"),
        (dict(omega=[0.0, 10.0], R=np.ones((2, 1)), L_hat=np.ones((1, 2)), zeta=[0, 0.1],
              n_rigid=0), "flexible"),
    ],
)
def test_modal_model_bad_input(kwargs, match):
    """Issue 2, criterion 5: each bad input raises InputError (a ValueError) naming it."""
    kw = {"n_rigid": 1, **kwargs}
    args = (kw.pop("omega"), kw.pop("R"), kw.pop("L_hat"))
    with pytest.raises(InputError, match=match) as info:
        ModalModel(*args, **kw)
    assert isinstance(info.value, ValueError)
    assert "expected" in str(info.value)


def test_discretize_bad_ts_and_outputs():
    m = _model()
    with pytest.raises(InputError, match="Ts"):
        m.discretize(0.0)
    with pytest.raises(InputError, match="outputs"):
        m.to_statespace("states")
    with pytest.raises(InputError, match="freq"):
        m.frf([0.0, 1.0])


# ------------------------------------------------------------------- FRF data
def test_frequency_response_save_load_bit_exact(tmp_path):
    """Issue 2, criterion 4: save/load round-trips bit-exactly."""
    rng = np.random.default_rng(3)
    f = np.sort(rng.uniform(1, 100, 50))
    H = rng.standard_normal((50, 3, 2)) + 1j * rng.standard_normal((50, 3, 2))
    frf = FrequencyResponse(f, H, output_xy=rng.random((3, 2)), input_xy=rng.random((2, 2)),
                            variance=rng.random((50, 3, 2)))
    path = frf.save(tmp_path / "data")
    assert path.name == "data.npz"
    back = FrequencyResponse.load(path)
    for name in ("freq", "H", "output_xy", "input_xy", "variance"):
        a, b = getattr(frf, name), getattr(back, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    assert not list(tmp_path.glob("*.tmp"))


def test_save_leaves_no_partial_file(tmp_path, monkeypatch):
    """A failing save removes its temporary file and leaves no target behind."""
    frf = FrequencyResponse([1.0, 2.0], np.ones((2, 1, 1)))

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError):
        frf.save(tmp_path / "x.npz")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "freq, H, kw, match",
    [
        ([1.0, 1.0], np.ones((2, 1, 1)), {}, "increasing"),
        ([2.0, 1.0], np.ones((2, 1, 1)), {}, "increasing"),
        ([0.0, 1.0], np.ones((2, 1, 1)), {}, "positive"),
        ([1.0, 2.0], np.ones((3, 1, 1)), {}, "H"),
        ([1.0, 2.0], np.ones((2, 1)), {}, "H"),
        ([1.0, 2.0], np.array([[[np.nan]], [[1.0]]]), {}, "finite"),
        ([1.0, np.inf], np.ones((2, 1, 1)), {}, "freq"),
        ([1.0, 2.0], np.ones((2, 1, 1)), {"variance": -np.ones((2, 1, 1))}, "variance"),
        ([1.0, 2.0], np.ones((2, 1, 1)), {"output_xy": np.ones((2, 2))}, "output_xy"),
    ],
)
def test_frequency_response_bad_input(freq, H, kw, match):
    with pytest.raises(InputError, match=match):
        FrequencyResponse(freq, H, **kw)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), n_flex=st.integers(1, 4), n_u=st.integers(1, 3),
       n_s=st.integers(1, 5))
def test_property_modal_frf_shapes(seed, n_flex, n_u, n_s):
    """Property (issue 2, criterion 4): modal -> FRF -> residues give back l_i r_i^T.

    For a well-separated lightly damped mode, ``H(j w_i) * (2 j zeta_i w_i^2)`` is
    dominated by the rank-one residue ``l_i r_i^T``; the exact partial-fraction
    identity ``H = sum_i l_i r_i^T g_i`` is checked to round-off.
    """
    m = _model(seed=seed, n_rigid=1, n_flex=n_flex, n_u=n_u, n_s=n_s)
    f = np.linspace(1.0, 200.0, 17)
    w = 2 * np.pi * f
    H = m.frf(f)
    g = 1.0 / (m.omega ** 2 - w[:, None] ** 2 + 2j * m.zeta * m.omega * w[:, None])
    Hsum = sum(np.einsum("s,u,k->ksu", m.L_hat[:, i], m.R[i], g[:, i]) for i in range(m.n_modes))
    assert H.shape == (f.size, n_s, n_u)
    assert np.allclose(H, Hsum, rtol=1e-12, atol=1e-14 * np.abs(H).max())
    # state-space view agrees too
    Gs = control.ss(*[getattr(m.to_statespace(), k) for k in "ABCD"])
    assert np.allclose(np.moveaxis(Gs(1j * w, squeeze=False), -1, 0), H, rtol=1e-9)
