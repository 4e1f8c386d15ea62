"""MIMO FRF estimation from time records: the H1 estimator with Welch averaging.

For every frequency line the segments' spectra ``U_k`` (``n_in``) and ``Y_k`` (``n_out``)
of all experiments are stacked into ``U`` (``n_in x K``) and ``Y`` (``n_out x K``); the
H1 estimate is the least-squares solution of ``Y = H U`` (Bendat & Piersol 2010, ch. 7;
Pintelon & Schoukens 2012, ch. 2),

.. math::

    \\hat H = S_{yu} S_{uu}^{-1}, \\qquad S_{yu} = Y U^H, \\; S_{uu} = U U^H .

Its variance comes from the residual spectra ``E = Y - \\hat H U``: with output noise
uncorrelated with the inputs, each output row is a linear regression with ``K - n_in``
degrees of freedom, so ``sigma_o^2 = ||E_o||^2 / (K - n_in)`` and
``var(H_oi) = sigma_o^2 [S_uu^{-1}]_ii``. Overlapping segments are not independent:
the variance is multiplied by ``1 + 2 sum_j c_j^2``, ``c_j`` the window's correlation at
a shift of ``j`` steps (Welch 1967), the variance-inflation factor of averaged overlapping
periodograms. The estimate describes the sampled system (inputs as sampled, e.g. the
zero-order hold of a digital drive), DESIGN.md section 2 for units and axis order.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.signal

from ._validate import as_array, check_positive, fail
from .modal import FrequencyResponse, ModalModel

__all__ = ["estimate_frf", "simulate_records"]

#: Smallest reciprocal condition number of ``S_uu`` accepted on a returned line: below
#: it the inputs are (numerically) linearly dependent there and ``H`` is not determined.
MIN_RCOND = 1e-10


def _experiments(name: str, value: Any, width: int | None) -> list[np.ndarray]:
    arrays = value if isinstance(value, (list, tuple)) else [value]
    if not arrays:
        raise fail(name, "at least one experiment", "an empty list")
    out = []
    for k, a in enumerate(arrays):
        a = as_array(f"{name}[{k}]" if len(arrays) > 1 else name, a, ndim=(1, 2))
        a = a[:, None] if a.ndim == 1 else a
        if width is not None and a.shape[1] != width:
            raise fail(f"{name}[{k}]", f"{width} columns (as in experiment 0)", a.shape[1])
        width = a.shape[1]
        if a.shape[1] == 0:
            raise fail(name, "at least one channel (column)", "0 columns")
        out.append(a)
    return out


def _overlap_factor(window: np.ndarray, step: int) -> float:
    """``1 + 2 sum_j c_j^2``: variance inflation of averages over overlapping segments."""
    w2 = float(np.sum(window ** 2))
    f = 1.0
    j = 1
    while j * step < window.size:
        c = float(np.sum(window[j * step:] * window[:window.size - j * step])) / w2
        f += 2.0 * c * c
        j += 1
    return f


def estimate_frf(u: Any, y: Any, fs: float, *, nperseg: int = 4096, window: Any = "hann",
                 noverlap: int | None = None, detrend: str | bool = "linear",
                 freq_range: Sequence[float] | None = None, hold: str | None = None,
                 output_xy: Any = None, input_xy: Any = None) -> FrequencyResponse:
    """MIMO H1 estimate with Welch averaging from one or several experiments.

    Parameters
    ----------
    u : array_like or list of array_like
        Forces per experiment, ``(n_samples, n_in)`` each (N).
    y : array_like or list of array_like
        Sensor signals per experiment, ``(n_samples, n_out)`` each, same lengths as ``u``.
    fs : float
        Sample rate in Hz.
    nperseg : int
        Segment length (frequency resolution ``fs / nperseg``).
    window : str, tuple or array_like
        Window, as :func:`scipy.signal.get_window` takes it (default Hann).
    noverlap : int, optional
        Overlap of consecutive segments (default ``nperseg // 2``).
    detrend : {"linear", "constant", False}
        Trend removed from every segment of every signal before the FFT (a rigid-body
        drift is linear over a segment).
    freq_range : (float, float), optional
        Band in Hz returned (default: every line above 0 Hz and below ``fs / 2``).
    hold : {None, "zoh"}
        ``"zoh"``: the forces were applied through a zero-order hold (a digital drive),
        whose response ``exp(-j w Ts / 2) sinc(w Ts / 2)`` is divided out, so the result
        approximates the continuous plant ``H(j w)`` of eq. (2) (up to aliasing of the
        response above ``fs / 2``); ``None``: the FRF of the sampled system.
    output_xy, input_xy : array_like, optional
        Sensor and actuator coordinates for the result.

    Returns
    -------
    FrequencyResponse
        ``H`` ``(n_freq, n_out, n_in)`` and its ``variance`` from the residual spectra.

    Raises
    ------
    InputError
        On mismatched or non-finite records, bad Welch settings, fewer segments than
        ``n_in + 1`` (no degrees of freedom left for the variance), or excitation that
        cannot separate the inputs (``S_uu`` singular on some returned line: the message
        names the lines and the inputs that are dependent there).
    """
    us = _experiments("u", u, None)
    ys = _experiments("y", y, None)
    if len(us) != len(ys):
        raise fail("y", f"{len(us)} experiments (as many as u)", len(ys))
    n_in, n_out = us[0].shape[1], ys[0].shape[1]
    for k, (a, b) in enumerate(zip(us, ys, strict=True)):
        if b.shape[1] != n_out:
            raise fail(f"y[{k}]", f"{n_out} columns (as in experiment 0)", b.shape[1])
        if a.shape[0] != b.shape[0]:
            raise fail(f"y[{k}]", f"{a.shape[0]} samples (as u[{k}])", b.shape[0])
    fs = check_positive("fs", fs)
    if isinstance(nperseg, bool) or not isinstance(nperseg, (int, np.integer)) or nperseg < 8:
        raise fail("nperseg", "an integer segment length >= 8", repr(nperseg))
    nperseg = int(nperseg)
    if noverlap is None:
        noverlap = nperseg // 2
    if (isinstance(noverlap, bool) or not isinstance(noverlap, (int, np.integer))
            or not 0 <= noverlap < nperseg):
        raise fail("noverlap", f"an integer in [0, {nperseg})", repr(noverlap))
    if hold not in (None, "zoh"):
        raise fail("hold", "None or 'zoh'", repr(hold))
    if detrend not in ("linear", "constant", False):
        raise fail("detrend", "'linear', 'constant' or False", repr(detrend))
    try:
        win = np.asarray(scipy.signal.get_window(window, nperseg)
                         if isinstance(window, (str, tuple)) else window, dtype=float)
    except (ValueError, TypeError) as exc:
        raise fail("window", "a scipy.signal window name or an array", f"{window!r} ({exc})"
                   ) from None
    if win.shape != (nperseg,) or not np.all(np.isfinite(win)) or not np.any(win):
        raise fail("window", f"{nperseg} finite values, not all zero", f"shape {win.shape}")
    step = nperseg - int(noverlap)
    freq = np.fft.rfftfreq(nperseg, 1.0 / fs)
    keep = (freq > 0) & (freq < fs / 2)
    if freq_range is not None:
        fr = as_array("freq_range", freq_range, shape=(2,))
        if not 0 <= fr[0] < fr[1]:
            raise fail("freq_range", "(low, high) in Hz with 0 <= low < high", fr.tolist())
        keep &= (freq >= fr[0]) & (freq <= fr[1])
    if not np.any(keep):
        raise fail("freq_range", f"a band holding lines of the grid fs / nperseg = "
                   f"{fs / nperseg:.6g} Hz below {fs / 2:.6g} Hz", freq_range)
    freq = freq[keep]
    U_all, Y_all = [], []
    for a, b in zip(us, ys, strict=True):
        if a.shape[0] < nperseg:
            continue
        starts = np.arange(0, a.shape[0] - nperseg + 1, step)
        idx = starts[:, None] + np.arange(nperseg)[None, :]
        for rec, dst in ((a, U_all), (b, Y_all)):
            seg = rec[idx]  # (K, nperseg, channels)
            if detrend:
                seg = scipy.signal.detrend(seg, axis=1, type=detrend)
            dst.append(np.fft.rfft(seg * win[None, :, None], axis=1)[:, keep, :])
    K = sum(s.shape[0] for s in U_all)
    if K < n_in + 1:
        raise fail("u", f"at least n_in + 1 = {n_in + 1} segments of nperseg = {nperseg} "
                   "samples over all experiments (one per input to separate them, one more "
                   "for the variance)", f"{K} segment(s)")
    U = np.concatenate(U_all, axis=0).transpose(1, 2, 0)  # (n_freq, n_in, K)
    Y = np.concatenate(Y_all, axis=0).transpose(1, 2, 0)  # (n_freq, n_out, K)
    Suu = U @ np.conj(np.swapaxes(U, 1, 2))
    Syu = Y @ np.conj(np.swapaxes(U, 1, 2))
    sv = np.linalg.svd(Suu, compute_uv=False)
    rcond = sv[:, -1] / np.maximum(sv[:, 0], np.finfo(float).tiny)
    bad = np.flatnonzero(rcond < MIN_RCOND)
    if bad.size:
        k = bad[0]
        _, _, vh = np.linalg.svd(Suu[k])
        dep = np.flatnonzero(np.abs(vh[-1]) > 0.1 * np.abs(vh[-1]).max()).tolist()
        raise fail("u", "excitation that separates the inputs (S_uu invertible on every "
                   "line: independent forces, e.g. uncorrelated noise per input or one "
                   "experiment per input)",
                   f"S_uu singular (rcond {rcond[k]:.1e}) on {bad.size} of {freq.size} lines "
                   f"from {freq[k]:.6g} Hz: inputs {dep} are not independently excited there")
    Suu_inv = np.linalg.inv(Suu)
    H = Syu @ Suu_inv
    E = Y - H @ U
    sigma2 = np.sum(np.abs(E) ** 2, axis=2) / (K - n_in)  # (n_freq, n_out)
    infl = _overlap_factor(win, step)
    var = infl * sigma2[:, :, None] * np.real(np.diagonal(Suu_inv, axis1=1, axis2=2))[:, None, :]
    if hold == "zoh":
        wT = 2 * np.pi * freq / fs
        zoh = (np.exp(-0.5j * wT) * np.sinc(wT / (2 * np.pi)))[:, None, None]
        H, var = H / zoh, var / np.abs(zoh) ** 2
    return FrequencyResponse(freq, H, output_xy=output_xy, input_xy=input_xy,
                             variance=np.maximum(var, 0.0))


def simulate_records(model: ModalModel, u: Any, fs: float, *, noise: float = 0.0,
                     seed: int | None = None) -> np.ndarray:
    """Sensor signals of a modal model driven by sampled forces (zero-order hold), from rest.

    Each mode of eq. (2) is discretised exactly (ZOH, DESIGN.md section 3) and filtered
    on its own (``scipy.signal.lfilter``), so long records are cheap; a full viscous
    ``D_m`` is simulated as one state-space system.

    Parameters
    ----------
    model : ModalModel
        The system (e.g. :meth:`spatial_hinf.WaferStage.truth_model`).
    u : array_like, shape (n_samples, n_in)
        Forces in N, held over each sample.
    fs : float
        Sample rate in Hz.
    noise : float
        Sensor noise: white Gaussian noise of standard deviation ``noise`` times each
        sensor's RMS signal is added.
    seed : int, optional
        Seed of the noise.

    Returns
    -------
    numpy.ndarray, shape (n_samples, n_out)

    Raises
    ------
    InputError
        On a wrong number of force channels, non-finite forces or a negative ``noise``.
    """
    if not isinstance(model, ModalModel):
        raise fail("model", "a ModalModel", type(model).__name__)
    u = as_array("u", u, ndim=(1, 2))
    u = u[:, None] if u.ndim == 1 else u
    if u.shape[1] != model.n_inputs:
        raise fail("u", f"{model.n_inputs} force channels (columns)", u.shape[1])
    Ts = 1.0 / check_positive("fs", fs)
    noise = check_positive("noise", noise, strict=False)
    f = u @ model.R.T  # modal forces (n_samples, n_m)
    if model.D_m is None:
        eta = np.empty_like(f)
        for i, (w, z) in enumerate(zip(model.omega, model.zeta, strict=True)):
            A = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])
            sysd = scipy.signal.cont2discrete((A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]),
                                               np.zeros((1, 1))), Ts,
                                              method="zoh")
            b, a = scipy.signal.ss2tf(*sysd[:4])
            eta[:, i] = scipy.signal.lfilter(b[0], a, f[:, i])
    else:
        G = model.discretize(Ts, outputs="modal")
        _, eta, _ = scipy.signal.dlsim((*(np.asarray(m) for m in (G.A, G.B, G.C, G.D)), Ts), u)
    y = eta @ model.L_hat.T
    if noise > 0:
        rng = np.random.default_rng(seed)
        y = y + noise * np.sqrt(np.mean(y ** 2, axis=0)) * rng.standard_normal(y.shape)
    return y
