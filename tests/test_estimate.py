"""estimate_frf (issue 15, Done-when 2): H1 from time records of the wafer-stage truth."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from spatial_hinf import FrequencyResponse, InputError, WaferStage, fit_modal
from spatial_hinf.estimate import estimate_frf, simulate_records

FS, NPERSEG = 1e4, 8192


@pytest.fixture(scope="module")
def truth():
    return WaferStage().truth_model()


def _forces(n, n_in, seed):
    # 2nd-order high-pass at 100 Hz: no force below it, so the free body's rigid-body
    # displacement stays stationary (its spectrum is flat, not 1/omega^2, at DC)
    sos = scipy.signal.butter(2, 100.0, "highpass", fs=FS, output="sos")
    return scipy.signal.sosfilt(sos, np.random.default_rng(seed).standard_normal((n, n_in)),
                                axis=0)


@pytest.fixture(scope="module")
def records(truth):
    u = _forces(NPERSEG * 16, 8, 0)
    return u, simulate_records(truth, u, FS, noise=0.01, seed=1)


def _sampled_frf(model, freq):
    """The truth as sampled through a zero-order hold: what the records relate."""
    G = model.discretize(1.0 / FS)
    A, B, C, D = (np.asarray(m) for m in (G.A, G.B, G.C, G.D))
    z = np.exp(2j * np.pi * freq / FS)
    return np.stack([C @ np.linalg.solve(zk * np.eye(A.shape[0]) - A, B) + D for zk in z])


def test_variance_is_calibrated(truth, records):
    """The actual error over the truth lies within the reported variance in distribution.

    For complex Gaussian errors ``|H - H_true|^2 / var`` is exponential with mean 1:
    median ln 2, 95 % quantile ln 20 (3.0), 99 % quantile ln 100 (4.6).
    """
    u, y = records
    est = estimate_frf(u, y, FS, nperseg=NPERSEG, freq_range=(150.0, 2200.0))
    assert est.H.shape == (int(np.sum((np.fft.rfftfreq(NPERSEG, 1 / FS) >= 150)
                                      & (np.fft.rfftfreq(NPERSEG, 1 / FS) <= 2200))), 34, 8)
    r = np.abs(est.H - _sampled_frf(truth, est.freq)) ** 2 / est.variance
    assert 0.9 < r.mean() < 1.15
    assert 0.6 < np.median(r) < 0.8
    assert 2.6 < np.quantile(r, 0.95) < 3.5
    assert 4.0 < np.quantile(r, 0.99) < 5.4
    # and it is not calibrated by accident: a variance 4x too small is visibly wrong
    assert np.mean(r / 4) < 0.3


def _modal_errors(fit, truth):
    nf = 6
    f, z = fit.model.freq_hz[3:], fit.model.zeta[3:]
    ft, zt = truth.freq_hz[3:3 + nf], truth.zeta[3:3 + nf]
    L, Lt = fit.model.L_hat[:, 3:], truth.L_hat[:, 3:3 + nf]
    mac = np.array([abs(L[:, i] @ Lt[:, i]) ** 2 / ((L[:, i] @ L[:, i]) * (Lt[:, i] @ Lt[:, i]))
                    for i in range(nf)])
    return np.abs(f / ft - 1).max(), np.abs(z / zt - 1).max(), mac.min()


def test_fit_on_the_estimate_matches_a_direct_frf(truth, records):
    """fit_modal(weights="variance") on the estimate (ZOH divided out) is as accurate as
    on the truth's FRF with noise of the same variance."""
    u, y = records
    est = estimate_frf(u, y, FS, nperseg=NPERSEG, freq_range=(150.0, 2200.0), hold="zoh",
                       output_xy=truth.sensor_xy, input_xy=truth.actuator_xy)
    rng = np.random.default_rng(2)
    e = (rng.standard_normal(est.H.shape) + 1j * rng.standard_normal(est.H.shape)) / np.sqrt(2)
    direct = FrequencyResponse(est.freq, truth.frf(est.freq) + np.sqrt(est.variance) * e,
                               output_xy=truth.sensor_xy, input_xy=truth.actuator_xy,
                               variance=est.variance)
    res = {}
    for name, data in (("estimate", est), ("direct", direct)):
        fit = fit_modal(data, n_flex=6, weights="variance")
        assert 0.9 < fit.noise_ratio < 1.1  # residual at the noise level the variance states
        res[name] = _modal_errors(fit, truth)
    (df_e, dz_e, mac_e), (df_d, dz_d, mac_d) = res["estimate"], res["direct"]
    assert df_e < 2e-5 and df_d < 2e-5  # frequencies to 0.002 %
    assert dz_e < 1e-2 and dz_d < 1e-2  # damping to 1 %
    assert mac_e > 0.99999 and mac_d > 0.99999


def test_one_experiment_per_input(truth):
    """Several experiments, each exciting one input: together they separate the inputs."""
    model = truth.select(inputs=range(2), outputs=range(3))
    us, ys = [], []
    for i in range(2):
        u = np.zeros((2048 * 6, 2))
        u[:, i] = _forces(2048 * 6, 1, 10 + i)[:, 0]
        us.append(u)
        ys.append(simulate_records(model, u, FS))
    est = estimate_frf(us, ys, FS, nperseg=2048, freq_range=(200.0, 1500.0))
    H = _sampled_frf(model, est.freq)
    # noiseless records: what remains is leakage (4.9 Hz lines against half-power
    # bandwidths of 6-36 Hz), random with the excitation, so the residual reports it too
    assert np.median(np.abs(est.H - H) / np.abs(H)) < 3e-2
    r = np.abs(est.H - H) ** 2 / est.variance
    assert 0.3 < np.median(r) < 1.5
    with pytest.raises(InputError, match=r"u: expected excitation that separates the inputs"
                                         r".* inputs \[1\] are not independently excited"):
        estimate_frf(us[0], ys[0], FS, nperseg=2048, freq_range=(200.0, 1500.0))


def test_refuses_bad_records(records):
    u, y = records
    u, y = u[:20000], y[:20000, :3]
    uc = u.copy()
    uc[:, 3] = 2.0 * uc[:, 5]
    cases = [
        ((uc, y, FS), {}, r"u: expected excitation .* inputs \[3, 5\] are not independently"),
        ((u, y, FS), {"nperseg": 8192}, r"u: expected at least n_in \+ 1 = 9 segments .* found 3"),
        ((u, y[:-1], FS), {}, r"y\[0\]: expected 20000 samples"),
        (([u, u], [y], FS), {}, r"y: expected 2 experiments"),
        (([u, u[:, :2]], [y, y], FS), {}, r"u\[1\]: expected 8 columns"),
        (([u, u], [y, y[:, :2]], FS), {}, r"y\[1\]: expected 3 columns"),
        (([], [], FS), {}, "u: expected at least one experiment"),
        ((u[:, :0], y, FS), {}, "u: expected at least one channel"),
        ((u, y, 0.0), {}, "fs: expected a finite positive"),
        ((u, y, FS), {"nperseg": 4}, "nperseg: expected an integer segment length >= 8"),
        ((u, y, FS), {"nperseg": 1024.0}, "nperseg: expected an integer"),
        ((u, y, FS), {"noverlap": 1024}, r"noverlap: expected an integer in \[0, 1024\)"),
        ((u, y, FS), {"detrend": "quadratic"}, "detrend: expected 'linear'"),
        ((u, y, FS), {"window": "nowindow"}, "window: expected a scipy.signal window"),
        ((u, y, FS), {"window": np.ones(3)}, "window: expected 1024 finite values"),
        ((u, y, FS), {"freq_range": (10.0, 5.0)}, "freq_range: expected"),
        ((u, y, FS), {"freq_range": (1.0, 2.0)}, "freq_range: expected a band holding lines"),
        ((u, y, FS), {"hold": "foh"}, "hold: expected None or 'zoh'"),
        ((np.where(np.arange(20000)[:, None] == 5, np.nan, u), y, FS), {},
         "u: expected finite values"),
    ]
    for args, kw, match in cases:
        kw = {"nperseg": 1024, **kw}
        with pytest.raises(InputError, match=match):
            estimate_frf(*args, **kw)


def test_simulate_records_arguments(truth):
    with pytest.raises(InputError, match="model: expected a ModalModel"):
        simulate_records(None, np.zeros((10, 8)), FS)
    with pytest.raises(InputError, match="u: expected 8 force channels"):
        simulate_records(truth, np.zeros((10, 3)), FS)
    with pytest.raises(InputError, match="noise: expected a finite non-negative"):
        simulate_records(truth, np.zeros((10, 8)), FS, noise=-1)


@pytest.mark.parametrize("coupling", [0.0, 0.3])
def test_simulate_records_is_the_zoh_system(coupling):
    """Per-mode filtering (modal damping) or state space (viscous D_m) equals the ZOH
    discretisation of eq. (2) run as one state-space system."""
    m = WaferStage(damping_coupling=coupling).truth_model(n_modes=9)
    u = np.random.default_rng(0).standard_normal((3000, 8))
    G = m.discretize(1.0 / FS)
    _, y_ss, _ = scipy.signal.dlsim((*(np.asarray(a) for a in (G.A, G.B, G.C, G.D)), 1 / FS), u)
    y = simulate_records(m, u, FS)
    # the rigid modes' double pole at z = 1 as a polynomial filter: ~1e-8 of the drift
    assert np.abs(y - y_ss).max() <= 1e-7 * np.abs(y_ss).max()
    noisy = simulate_records(m, u, FS, noise=0.01, seed=3)
    ratio = np.std(noisy - y, axis=0) / np.sqrt(np.mean(y ** 2, axis=0))
    assert np.all(np.abs(ratio - 0.01) < 0.002)  # 1 % of each sensor's RMS
