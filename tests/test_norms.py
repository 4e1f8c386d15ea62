"""Tests of the independent H-infinity norm (Bruinsma & Steinbuch 1990)."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from spatial_hinf.errors import InputError
from spatial_hinf.lti import bilinear_d2c, ss_data
from spatial_hinf.synthesis import hinf_norm
from spatial_hinf.synthesis.norms import sigma_max


def _stable_random(seed: int, discrete: bool) -> control.StateSpace:
    rng = np.random.default_rng(seed)
    n, p, m = int(rng.integers(1, 12)), int(rng.integers(1, 4)), int(rng.integers(1, 4))
    a = rng.standard_normal((n, n))
    if discrete:
        a *= 0.95 / max(1e-9, np.max(np.abs(np.linalg.eigvals(a))))
    else:
        a -= (np.max(np.linalg.eigvals(a).real) + rng.uniform(0.01, 1.0)) * np.eye(n)
    d = rng.standard_normal((p, m)) * (seed % 3 != 0)
    return control.StateSpace(a, rng.standard_normal((n, m)), rng.standard_normal((p, n)), d,
                              0.1 if discrete else 0)


def _sweep(sys: control.StateSpace) -> tuple[float, float]:
    """Dense sweep maximum and its local refinement (continuous-equivalent frequency)."""
    a, b, c, d = ss_data(sys)
    if sys.dt:
        a, b, c, d = bilinear_d2c(a, b, c, d)
    if sys.dt:  # the whole unit circle, theta in [0, pi] -> omega = tan(theta / 2)
        w = np.tan(0.5 * np.linspace(0.0, np.pi * (1 - 1e-9), 6000))
    else:
        w = np.concatenate([[0.0], np.logspace(-4, 4, 6000)])
    vals = np.array([sigma_max(a, b, c, d, x) for x in w])
    k = int(np.argmax(vals))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    res = minimize_scalar(lambda x: -sigma_max(a, b, c, d, x), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-13})
    return float(vals.max()), max(float(vals.max()), float(-res.fun))


@pytest.mark.parametrize("seed", range(30))
def test_norm_vs_sweep(seed: int) -> None:
    sys = _stable_random(seed, discrete=bool(seed % 2))
    h = hinf_norm(sys)
    sweep, refined = _sweep(sys)
    assert h >= sweep * (1 - 1e-12)  # never below a dense sweep
    assert h <= refined * (1 + 1e-6)  # and within 1e-6 above its local refinement


def test_stiff_closed_loop_vs_sweep() -> None:
    """A stiff closed loop (8 states, poles 0.33 .. 8.9e7 rad/s; data/stiff_closed_loop.npz:
    seeded random D12 = 0 plant 36 of tests/_fixtures_synthesis.py closed with a high-gain
    controller, D_K = 1.6e8). Its Hamiltonian pushes the crossing eigenvalues off the axis:
    the level iteration alone stopped at 1.376 for a peak of 1.441 near 0.47 rad/s, and a
    synthesis 'certified' that controller. Never below the sweep, within 1e-6 of its
    refinement."""
    m = np.load(Path(__file__).parent / "data" / "stiff_closed_loop.npz")
    sys = control.ss(m["A"], m["B"], m["C"], m["D"])
    assert np.max(np.abs(np.linalg.eigvals(m["A"]))) > 1e7
    a, b, c, d = ss_data(sys)
    w = np.logspace(-2, 9, 20000)
    vals = np.array([sigma_max(a, b, c, d, x) for x in w])
    k = int(np.argmax(vals))
    res = minimize_scalar(lambda x: -sigma_max(a, b, c, d, x), bounds=(w[k - 1], w[k + 1]),
                          method="bounded", options={"xatol": 1e-13})
    h = hinf_norm(sys)
    assert h >= vals.max() * (1 - 1e-12)
    assert h <= max(vals.max(), -res.fun) * (1 + 1e-6)


@pytest.mark.parametrize("seed", range(20))
def test_norm_vs_python_control(seed: int) -> None:
    pytest.importorskip("slycot", reason="control.norm(sys, 'inf') needs slycot (ab13dd)")
    sys = _stable_random(100 + seed, discrete=bool(seed % 2))
    ref = control.norm(sys, "inf")  # SLICOT AB13DD via python-control
    assert hinf_norm(sys) == pytest.approx(ref, rel=1e-6)


def test_unstable_is_inf() -> None:
    assert hinf_norm(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]])) == np.inf
    assert hinf_norm(control.ss([[1.2]], [[1.0]], [[1.0]], [[0.0]], 1.0)) == np.inf
    assert hinf_norm(control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])) == np.inf  # marginal


def test_static_and_known_values() -> None:
    d = np.array([[3.0, 0.0], [0.0, -4.0]])
    assert hinf_norm(d) == pytest.approx(4.0, rel=1e-12)
    assert hinf_norm(control.ss([], [], [], d)) == pytest.approx(4.0, rel=1e-8)
    # 1/(s + 1): peak 1 at DC;  w0^2/(s^2 + 2 z w0 s + w0^2): 1/(2 z sqrt(1 - z^2))
    assert hinf_norm(control.ss(control.tf([1], [1, 1]))) == pytest.approx(1.0, rel=1e-8)
    z = 0.01
    g = control.ss(control.tf([1e6], [1, 2 * z * 1e3, 1e6]))
    assert hinf_norm(g) == pytest.approx(1 / (2 * z * np.sqrt(1 - z**2)), rel=1e-8)
    # discrete 1/(z - 0.5): peak 2 at z = 1
    assert hinf_norm(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)) == pytest.approx(
        2.0, rel=1e-8)


def test_bad_input() -> None:
    with pytest.raises(InputError, match="sys"):
        hinf_norm(control.tf([1], [1, 1]))
    with pytest.raises(InputError, match="finite"):
        hinf_norm(np.array([[np.nan]]))
    with pytest.raises(InputError, match="rtol"):
        hinf_norm(np.eye(2), rtol=-1)
