"""fit_modal (step I1): benchmark criteria of issue 3, exact recovery, bad input.

Reference values: the benchmark truth is :class:`spatial_hinf.WaferStage` (its
``model(6)``: 3 rigid + 6 flexible modes of the 27-mode plate that generated the
data); synthetic cases are generated here from random small modal models.
Tolerances are the issue's acceptance criteria.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spatial_hinf.errors import InputError
from spatial_hinf.identification import ModalFit, fit_modal
from spatial_hinf.modal import FrequencyResponse, ModalModel
from spatial_hinf.wafer_stage import WaferStage


def mac(a: np.ndarray, b: np.ndarray) -> float:
    return float(abs(a @ b) ** 2 / ((a @ a) * (b @ b)))


def _small_model(seed: int = 0, n_flex: int = 3, n_s: int = 6, n_u: int = 3,
                 fmin: float = 50.0, spacing: float = 1.35) -> ModalModel:
    """3 affine rigid modes + ``n_flex`` well-separated flexible modes on random points."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 0.4, (n_s, 2))
    center = 0.5 * (xy.min(0) + xy.max(0))
    f = fmin * spacing ** np.arange(n_flex) * rng.uniform(0.97, 1.03, n_flex)
    omega = np.concatenate([np.zeros(3), 2 * np.pi * f])
    L = np.column_stack([np.ones(n_s), xy - center, rng.standard_normal((n_s, n_flex))])
    L[:, 3:] /= np.abs(L[:, 3:]).max(0)
    for i in range(3, 3 + n_flex):   # our normalisation: unit peak, largest entry positive
        L[:, i] *= np.sign(L[np.argmax(np.abs(L[:, i])), i])
    R = rng.choice([-1.0, 1.0], (3 + n_flex, n_u)) * rng.uniform(0.3, 1.5, (3 + n_flex, n_u))
    zeta = np.concatenate([np.zeros(3), rng.uniform(0.005, 0.015, n_flex)])
    return ModalModel(omega, R, L, zeta=zeta, n_rigid=3, sensor_xy=xy,
                      actuator_xy=rng.uniform(0, 0.4, (n_u, 2)))


def _frf(model: ModalModel, n_lines: int = 600, fmax: float | None = None) -> FrequencyResponse:
    fmax = 1.3 * model.freq_hz.max() if fmax is None else fmax
    f = np.linspace(1.0, fmax, n_lines)
    return FrequencyResponse(f, model.frf(f), output_xy=model.sensor_xy,
                             input_xy=model.actuator_xy)


# ------------------------------------------------------------------ benchmark (issue 3)
@pytest.fixture(scope="module")
def bench():
    ws = WaferStage()
    frf = ws.measure_frf(noise=0.01, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        fit = fit_modal(frf, n_flex=6)
    return ws, frf, fit


def test_benchmark_modes(bench):
    """Criterion 1: frequencies <= 0.02 %, damping <= 2 %, MAC >= 0.9995 (L_hat and R)."""
    ws, _, fit = bench
    truth, m = ws.model(6), fit.model
    assert fit.converged
    assert m.n_rigid == 3 and m.n_modes == 9
    for i in range(3, 9):
        assert abs(m.omega[i] / truth.omega[i] - 1) <= 2e-4, i
        assert abs(m.zeta[i] / truth.zeta[i] - 1) <= 0.02, i
        assert mac(m.L_hat[:, i], truth.L_hat[:, i]) >= 0.9995, i
        assert mac(m.R[i], truth.R[i]) >= 0.9995, i
        assert abs(np.abs(m.L_hat[:, i]).max() - 1) < 1e-12   # documented normalisation


def test_benchmark_rigid_rows(bench):
    """Criterion 1: rigid-body input rows within 0.5 % (same affine normalisation as truth)."""
    ws, frf, fit = bench
    truth, m = ws.model(6), fit.model
    np.testing.assert_allclose(fit.center, ws.center, atol=1e-12)
    np.testing.assert_allclose(m.L_hat[:, :3], truth.L_hat[:, :3], atol=1e-12)
    for i in range(3):
        assert np.linalg.norm(m.R[i] - truth.R[i]) / np.linalg.norm(truth.R[i]) <= 5e-3, i


def test_benchmark_residual_at_noise_level(bench):
    """Criterion 2: residual FRF error at the noise level (ratio measured 1.06)."""
    _, frf, fit = bench
    assert fit.noise_ratio is not None and 0.9 < fit.noise_ratio < 1.15
    assert fit.error < 0.02   # 1 % relative noise -> ~1.4 % rms relative error
    assert fit.channel_error.shape == (34, 8) and np.all(np.isfinite(fit.channel_error))
    assert fit.residual is not None and fit.residual.shape == (34, 8)
    # the upper-residual pseudo-modes sit above the band (the 7th mode is at 2296 Hz)
    assert np.all(fit.upper_modes[:, 0] > frf.freq[-1])
    H = fit.predict()
    assert H.shape == frf.H.shape and np.all(np.isfinite(H))


def test_benchmark_mode_table(bench):
    _, _, fit = bench
    assert len(fit.modes) == 9
    flex = [r for r in fit.modes if r.kind == "flexible"]
    assert [r.mode for r in flex] == list(range(3, 9))
    assert all(r.contribution > 0 for r in fit.modes)   # every mode is supported by the data
    assert abs(sum(r.energy for r in fit.modes) - 1) < 1e-12
    np.testing.assert_allclose([r.freq_hz for r in flex], fit.model.freq_hz[3:])


def test_result_is_frozen(bench):
    _, _, fit = bench
    assert isinstance(fit, ModalFit)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fit.error = 0.0
    with pytest.raises(ValueError):
        fit.channel_error[0, 0] = 1.0


@pytest.mark.slow
def test_viscous_nonproportional():
    """Criterion 3: full D_m on a non-proportionally damped truth: undamped omega within 0.05 %.

    Compared with the undamped omega of the truth (what ModalModel.omega holds);
    measured 2e-5 at worst, also for the damped eigenfrequencies.
    """
    ws = WaferStage(damping_coupling=0.3)
    frf = ws.measure_frf(noise=0.01, seed=0)
    fit = fit_modal(frf, n_flex=6, damping="viscous")
    truth, m = ws.model(6), fit.model
    assert m.D_m is not None and fit.converged
    np.testing.assert_allclose(m.D_m[:3], 0.0)
    np.testing.assert_allclose(m.omega[3:], truth.omega[3:], rtol=5e-4)
    assert fit.noise_ratio < 1.3
    for i in range(3, 9):
        assert mac(m.L_hat[:, i], truth.L_hat[:, i]) >= 0.999


# ------------------------------------------------------------------ exact recovery
def test_noise_free_recovery():
    """A noise-free FRF of a small model is recovered to ~1e-8 (no residual in the data)."""
    true = _small_model(seed=3)
    fit = fit_modal(_frf(true), n_flex=3, residual="none")
    m = fit.model
    np.testing.assert_allclose(m.omega, true.omega, rtol=1e-8)
    np.testing.assert_allclose(m.zeta, true.zeta, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(m.L_hat, true.L_hat, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(m.R, true.R, rtol=1e-7, atol=1e-8 * np.abs(true.R).max())
    assert fit.error < 1e-8 and fit.noise_ratio is None and fit.residual is None


def test_noise_free_viscous_recovery():
    """A balanced viscous model is recovered exactly (its D_m included)."""
    base = _small_model(seed=5, n_flex=3)
    L, R = base.L_hat.copy(), base.R.copy()
    for i in range(3, 6):   # balance the truth (the documented viscous normalisation)
        c = np.sqrt(np.sqrt(np.mean(R[i] ** 2)) / np.sqrt(np.mean(L[:, i] ** 2)))
        L[:, i] *= c
        R[i] /= c
    D = np.zeros((6, 6))
    d = 2 * base.zeta[3:] * base.omega[3:]
    D[3:, 3:] = np.diag(d) + 0.3 * np.sqrt(np.outer(d, d)) * np.array(
        [[0, 1, -1], [1, 0, 1], [-1, 1, 0]]) * 0.5
    true = ModalModel(base.omega, R, L, D_m=D, n_rigid=3, sensor_xy=base.sensor_xy,
                      actuator_xy=base.actuator_xy)
    fit = fit_modal(_frf(true), n_flex=3, damping="viscous", residual="none")
    m = fit.model
    np.testing.assert_allclose(m.omega, true.omega, rtol=1e-8)
    np.testing.assert_allclose(m.D_m, true.D_m, rtol=1e-5, atol=1e-6 * np.abs(D).max())
    assert fit.error < 1e-7


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n_flex=st.integers(1, 4))
def test_property_noise_free_fit_recovers_model(seed, n_flex):
    """Property: the fit of a noise-free FRF of a random small model reproduces it."""
    true = _small_model(seed=seed, n_flex=n_flex, n_s=5, n_u=2)
    fit = fit_modal(_frf(true, n_lines=500), n_flex=n_flex, residual="none")
    np.testing.assert_allclose(fit.model.omega, true.omega, rtol=1e-6)
    f = np.linspace(1, 1.3 * true.freq_hz.max(), 97)
    H0 = true.frf(f)
    assert np.abs(fit.model.frf(f) - H0).max() <= 1e-6 * np.abs(H0).max()


def test_init_and_free_rigid_and_heave_only():
    true = _small_model(seed=7)
    frf = _frf(true)
    fit = fit_modal(frf, n_flex=3, residual="none",
                    init={"omega": true.omega[3:] * 1.002, "zeta": true.zeta[3:] * 1.2})
    np.testing.assert_allclose(fit.model.omega, true.omega, rtol=1e-8)
    fit2 = fit_modal(frf, n_flex=3, residual="none", init=true)
    np.testing.assert_allclose(fit2.model.omega, true.omega, rtol=1e-8)
    fit3 = fit_modal(frf, n_flex=3, residual="none", rigid_shapes="free")
    np.testing.assert_allclose(fit3.model.omega, true.omega, rtol=1e-7)
    f = frf.freq
    np.testing.assert_allclose(fit3.model.frf(f), frf.H, rtol=0,
                               atol=1e-7 * np.abs(frf.H).max())
    # heave only: a model with a single rigid mode
    one = ModalModel(np.concatenate([[0.0], true.omega[3:]]), true.R[[0, 3, 4, 5]],
                     true.L_hat[:, [0, 3, 4, 5]], zeta=true.zeta[[0, 3, 4, 5]], n_rigid=1,
                     sensor_xy=true.sensor_xy, actuator_xy=true.actuator_xy)
    fit4 = fit_modal(_frf(one), n_flex=3, n_rigid=1, residual="constant")
    np.testing.assert_allclose(fit4.model.omega, one.omega, rtol=1e-7)


def test_nonconvergence_warns():
    true = _small_model(seed=1)
    frf = _frf(true)
    with pytest.warns(RuntimeWarning, match="did not converge.*init="):
        fit = fit_modal(frf, n_flex=3, max_iter=1,
                        init={"omega": true.omega[3:] * 1.01, "zeta": true.zeta[3:]})
    assert not fit.converged and fit.iterations == 1


def _sub_campaign(n_out: int, n_in: int, fmax: float, seed: int):
    """The first ``n_out`` sensors and ``n_in`` actuators of the wafer stage, 2400 lines."""
    ws = WaferStage()
    full = ws.measure_frf(freq=np.linspace(1.0, fmax, 2400), noise=0.01, seed=seed)
    frf = FrequencyResponse(full.freq, full.H[:, :n_out, :n_in],
                            output_xy=full.output_xy[:n_out], input_xy=full.input_xy[:n_in],
                            variance=full.variance[:, :n_out, :n_in])
    return frf, ws.truth_model(frf.output_xy, frf.input_xy, n_modes=9)


@pytest.fixture(scope="module")
def band_edge_frf():
    """24 outputs x 6 inputs, band up to 2250 Hz (the 7th mode is at 2296 Hz)."""
    return _sub_campaign(24, 6, 2250.0, seed=3)


@pytest.mark.parametrize("case", ["band_edge", "few_channels"])
def test_fit_at_noise_floor_does_not_warn(case, band_edge_frf):
    """Issue 17: fits whose residual is at the noise level (ratio within 10 % of 1)
    converge without a warning: an unmodelled mode just above the band (measured: 3
    iterations on all lines, noise ratio 1.04), and 12 x 4 channels whose two upper
    pseudo-modes merge (before the rule ignored undetermined directions: a warning after
    60 iterations at noise ratio 1.004; now 4)."""
    frf, truth = band_edge_frf if case == "band_edge" else _sub_campaign(12, 4, 2000.0, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        fit = fit_modal(frf, n_flex=6)
    assert fit.converged and 0.9 < fit.noise_ratio < 1.1
    np.testing.assert_allclose(fit.model.omega[3:], truth.omega[3:], rtol=2e-4)
    for i in range(3, 9):
        assert mac(fit.model.L_hat[:, i], truth.L_hat[:, i]) >= 0.9995, i


def test_too_few_iterations_warn_on_noisy_data(band_edge_frf):
    """The warning still tells the truth: one iteration does not reach the noise floor."""
    frf, _ = band_edge_frf
    with pytest.warns(RuntimeWarning, match="did not converge in 1 iterations"):
        fit = fit_modal(frf, n_flex=6, max_iter=1)
    assert not fit.converged and fit.iterations == 1


@pytest.mark.parametrize("viscous", [False, True])
def test_gauss_newton_system_matches_finite_differences(viscous):
    """``J^T W r`` and ``J^T W J`` assembled on the real-rational moment basis equal those
    of a central-difference Jacobian of the weighted residual (all parameters)."""
    from spatial_hinf import identification as ident

    true = _small_model(seed=8, n_flex=3, n_s=5, n_u=2)
    frf = _frf(true, n_lines=200)
    rng = np.random.default_rng(0)
    H = np.asarray(frf.H) * (1 + 0.01 * rng.standard_normal(frf.H.shape))
    W2 = 1 / np.abs(H) ** 2
    prob = ident._Problem(np.asarray(frf.freq), H, W2, 3, 3, viscous=viscous,
                          free_rigid=False, use_res=True, n_pm=1)
    w, w_top = true.omega[3:], prob.w[-1]
    Dm = np.diag(2 * true.zeta[3:] * w)
    if viscous:
        Dm = Dm + 0.2 * np.sqrt(np.outer(np.diag(Dm), np.diag(Dm))) * (1 - np.eye(3))
    st = ident._State(w * 1.001, Dm, true.R.copy(), true.L_hat[:, 3:].copy(),
                      true.L_hat[:, :3].copy(), 1e-3 * rng.standard_normal((5, 2)),
                      np.array([[1.1 * w_top, 0.02 * w_top]]),
                      1e3 * rng.standard_normal((1, 5, 2)))
    A, g, _ = prob.normal_equations(st)
    JTJ = A.dense()
    x = prob.pack(st)

    def wres(v):
        r = prob.H - prob.predict(prob.unpack(v, st))
        return np.concatenate([(np.sqrt(W2) * r).real.ravel(), (np.sqrt(W2) * r).imag.ravel()])

    # relative steps 1e-5: truncation (h^2) and rounding (1/h) errors both near 1e-7
    h = 1e-5 * np.maximum(np.abs(x), np.abs(x).max() * 1e-6)
    J = np.column_stack([-(wres(x + hi * e) - wres(x - hi * e)) / (2 * hi)
                         for hi, e in zip(h, np.eye(x.size), strict=True)])
    d = np.sqrt(np.diag(J.T @ J))
    np.testing.assert_allclose(JTJ / np.outer(d, d), (J.T @ J) / np.outer(d, d), atol=5e-6)
    np.testing.assert_allclose(g / d, (J.T @ wres(x)) / d, atol=5e-6 * np.abs(g / d).max())


def test_plot_frf_fit():
    mpl = pytest.importorskip("matplotlib")
    mpl.use("Agg")
    from spatial_hinf._plot_identification import plot_frf_fit

    true = _small_model(seed=2)
    frf = _frf(true, n_lines=200)
    fit = fit_modal(frf, n_flex=3, residual="none")
    fig = plot_frf_fit(fit, frf, channels=[(0, 0), (5, 2)])
    ax_m, ax_p = fig.axes[:2]
    assert "dB" in ax_m.get_ylabel() and "Hz" in ax_p.get_xlabel()
    assert "deg" in ax_p.get_ylabel() and len(ax_m.get_lines()) == 4
    assert ax_m.get_legend() is not None
    with pytest.raises(InputError, match="channels"):
        plot_frf_fit(fit, frf, channels=[(6, 0)])
    mpl.pyplot.close(fig)


# ------------------------------------------------------------------ bad input (criterion 5)
@pytest.fixture(scope="module")
def small_frf():
    return _frf(_small_model(seed=0), n_lines=300)


def test_nan_in_H_rejected(small_frf):
    bad = dataclasses.replace(small_frf)
    H = np.array(bad.H)
    H[10, 0, 0] = np.nan
    object.__setattr__(bad, "H", H)     # bypasses FrequencyResponse validation
    with pytest.raises(InputError, match=r"frf\.H.*finite"):
        fit_modal(bad, n_flex=3)


def test_too_few_resonances(small_frf):
    with pytest.raises(InputError, match=r"n_flex.*found in the band: 3"):
        fit_modal(small_frf, n_flex=5)
    with pytest.raises(InputError, match=r"n_flex.*found in the band: 1"):
        fit_modal(small_frf, n_flex=2, freq_range=(1.0, 60.0))


@pytest.mark.parametrize("n_flex", [-1, 1.5, True])
def test_bad_n_flex(small_frf, n_flex):
    with pytest.raises(InputError, match="n_flex"):
        fit_modal(small_frf, n_flex=n_flex)


def test_output_xy_missing(small_frf):
    frf = FrequencyResponse(small_frf.freq, small_frf.H, input_xy=small_frf.input_xy)
    with pytest.raises(InputError, match=r"output_xy.*affine"):
        fit_modal(frf, n_flex=3)
    with pytest.raises(InputError, match="n_rigid"):
        fit_modal(small_frf, n_flex=3, n_rigid=2)


@pytest.mark.parametrize("kw, name", [({"damping": "rayleigh"}, "damping"),
                                      ({"weights": "abs"}, "weights"),
                                      ({"rigid_shapes": "spline"}, "rigid_shapes"),
                                      ({"residual": "lower"}, "residual")])
def test_unknown_strings(small_frf, kw, name):
    with pytest.raises(InputError, match=name):
        fit_modal(small_frf, n_flex=3, **kw)


@pytest.mark.parametrize("fr", [(3000.0, 4000.0), (0.1, 100.0), (100.0, 50.0), (1.0, 1e5)])
def test_freq_range_outside_data(small_frf, fr):
    with pytest.raises(InputError, match="freq_range"):
        fit_modal(small_frf, n_flex=3, freq_range=fr)


def test_variance_weights_need_variance(small_frf):
    with pytest.raises(InputError, match="weights"):
        fit_modal(small_frf, n_flex=3, weights="variance")


def test_bad_init(small_frf):
    with pytest.raises(InputError, match="init"):
        fit_modal(small_frf, n_flex=3, init={"omega": [1.0, 2.0]})
    with pytest.raises(InputError, match="init"):
        fit_modal(small_frf, n_flex=3, init={"omega": [1.0, 2.0], "zeta": [0.1, 0.1]})
    with pytest.raises(InputError, match="init"):
        fit_modal(small_frf, n_flex=3, init=[1.0, 2.0, 3.0])


def test_not_a_frequency_response():
    with pytest.raises(InputError, match="frf"):
        fit_modal(np.zeros((3, 2, 2)), n_flex=1)


def test_center_override_changes_only_the_rigid_coordinates():
    """``center=`` moves the tilt axes: rigid rows change, the fitted FRF does not."""
    true = _small_model(seed=4)
    frf = _frf(true, n_lines=400)
    a = fit_modal(frf, n_flex=3, residual="none")
    c = np.asarray(a.center) + [0.05, -0.02]
    b = fit_modal(frf, n_flex=3, residual="none", center=c)
    np.testing.assert_allclose(b.center, c)
    np.testing.assert_allclose(b.model.L_hat[:, 1:3], frf.output_xy - c, atol=1e-14)
    assert np.abs(b.model.R[0] - a.model.R[0]).max() > 1e-6 * np.abs(a.model.R[0]).max()
    np.testing.assert_allclose(b.model.frf(frf.freq), a.model.frf(frf.freq), rtol=0,
                               atol=1e-9 * np.abs(frf.H).max())
    with pytest.raises(InputError, match="center"):
        fit_modal(frf, n_flex=3, center=[0.1])


def test_spurious_mode_warns():
    """A mode the data do not support is reported, not silently returned."""
    true = _small_model(seed=6)
    frf = _frf(true, n_lines=400)
    om = np.sort(np.concatenate([true.omega[3:], [true.omega[4] * 1.17]]))
    with pytest.warns(RuntimeWarning, match="possibly spurious"):
        fit_modal(frf, n_flex=4, residual="none",
                  init={"omega": om, "zeta": np.full(4, 0.01)}, max_iter=30)
