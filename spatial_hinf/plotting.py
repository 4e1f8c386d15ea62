"""Figures (optional ``plot`` extra: ``pip install spatial-hinf[plot]``).

One colour per controller throughout the library: :data:`COLORS`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .modal import FrequencyResponse

__all__ = ["COLORS", "plot_frf", "require_matplotlib"]

#: Colours used for the global, local and trajectory-aware designs in every figure.
COLORS = {"global": "#1f77b4", "local": "#d62728", "trajectory": "#9467bd", "measured": "0.55",
          "model": "#2ca02c"}


def require_matplotlib() -> Any:
    """Import ``matplotlib.pyplot`` with the non-interactive Agg backend (for Figs. 8-12).

    Returns
    -------
    module
        ``matplotlib.pyplot``.

    Raises
    ------
    ImportError
        With the install hint when matplotlib is missing.
    """
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("plotting needs matplotlib: pip install 'spatial-hinf[plot]'") from exc
    return plt


def plot_frf(frf: FrequencyResponse, channels: Sequence[tuple[int, int]] = ((0, 0),),
             *, title: str | None = None) -> Any:
    """Bode magnitude/phase plot of selected channels of measured FRF data (paper Fig. 8).

    Parameters
    ----------
    frf : FrequencyResponse
        The data (``freq`` in Hz, ``H`` of shape ``(n_freq, n_out, n_in)``).
    channels : sequence of (output, input)
        Channels to draw.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = require_matplotlib()
    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    for o, i in channels:
        h = frf.H[:, o, i]
        (line,) = ax_m.loglog(frf.freq, np.abs(h), lw=1, label=f"y{o + 1} / u{i + 1}")
        ax_p.semilogx(frf.freq, np.degrees(np.unwrap(np.angle(h))), lw=1,
                      color=line.get_color())
    ax_m.set_ylabel("magnitude [m/N]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_p.grid(True, which="both", alpha=0.3)
    ax_m.legend(loc="upper right", fontsize=8)
    if title:
        ax_m.set_title(title)
    fig.tight_layout()
    return fig
