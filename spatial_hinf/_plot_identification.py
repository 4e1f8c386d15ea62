"""Measured versus fitted FRFs of a modal fit (like paper Fig. 8)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ._validate import fail
from .modal import FrequencyResponse

__all__ = ["plot_frf_fit"]


def plot_frf_fit(fit: Any, frf: FrequencyResponse,
                 channels: Sequence[tuple[int, int]] = ((0, 0),), *,
                 residual: bool = True, ax: Any = None) -> Any:
    """Plot measured and fitted FRFs: magnitude in dB and phase in degrees.

    Parameters
    ----------
    fit : ModalFit
        Result of :func:`spatial_hinf.identification.fit_modal`.
    frf : FrequencyResponse
        The measured data (plotted on all its lines).
    channels : sequence of (output, input)
        Channels to draw (default: ``[(0, 0)]``).
    residual : bool
        Include the upper residual in the fitted curve (as fitted); ``False`` shows
        the returned :class:`~spatial_hinf.modal.ModalModel` alone.
    ax : sequence of two matplotlib Axes, optional
        Magnitude and phase axes to draw into (default: a new figure).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ImportError
        If matplotlib is missing (``pip install spatial-hinf[plot]``).
    InputError
        If a channel index is out of range.
    """
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("plot_frf_fit needs matplotlib: pip install spatial-hinf[plot]") \
            from exc
    if not isinstance(frf, FrequencyResponse):
        raise fail("frf", "a FrequencyResponse", type(frf).__name__)
    try:
        chans = [(int(o), int(i)) for o, i in channels]
    except (TypeError, ValueError):
        raise fail("channels", "a sequence of (output, input) index pairs", repr(channels)) \
            from None
    ny, nu = frf.H.shape[1:]
    if not chans or any(not (0 <= o < ny and 0 <= i < nu) for o, i in chans):
        raise fail("channels", f"(output, input) pairs within ({ny}, {nu})", chans)
    if ax is None:
        fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(7.5, 5.5),
                                         gridspec_kw={"height_ratios": [2, 1]})
    else:
        ax_m, ax_p = ax
        fig = ax_m.figure
    f = np.asarray(frf.freq)
    Hf = fit.predict(f, residual=residual)
    colors = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0", "C1", "C2"])
    for n, (o, i) in enumerate(chans):
        c = colors[n % len(colors)]
        lab = f"y{o + 1}/u{i + 1}"
        ax_m.semilogx(f, 20 * np.log10(np.abs(frf.H[:, o, i])), color=c, lw=0.8, alpha=0.6,
                      label=f"{lab} measured")
        ax_m.semilogx(f, 20 * np.log10(np.abs(Hf[:, o, i])), "--", color=c, lw=1.2,
                      label=f"{lab} fit")
        ph_m = np.degrees(np.unwrap(np.angle(frf.H[:, o, i])))
        ph_f = np.degrees(np.unwrap(np.angle(Hf[:, o, i])))
        ph_f += 360.0 * np.round((ph_m[0] - ph_f[0]) / 360.0)   # same branch at the start
        ax_p.semilogx(f, ph_m, color=c, lw=0.8, alpha=0.6)
        ax_p.semilogx(f, ph_f, "--", color=c, lw=1.2)
    ax_m.set_ylabel("magnitude [dB re 1 m/N]")
    ax_m.set_title(f"measured vs fitted FRF (relative error {fit.error:.3g})")
    ax_m.legend(fontsize=8, ncol=2)
    ax_m.grid(True, which="both", alpha=0.3)
    ax_p.set_ylabel("phase [deg] (unwrapped)")
    ax_p.set_xlabel("frequency [Hz]")
    ax_p.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig
