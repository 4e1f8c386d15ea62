"""
Identify a modal model from MIMO FRF data
=========================================

Step I1 of the paper (Sec. 3.2): fit the grey-box modal model of eqs. (2)
and (4),

.. math::

   H(j\\omega) = \\hat{\\mathcal{L}}\\,(\\Omega^2 - \\omega^2 I + j\\omega D_m)^{-1}
   \\mathcal{R},

to a measured multi-input multi-output frequency response, with the three
rigid-body modes of the free stage enforced a priori. The result is a
:class:`~spatial_hinf.modal.ModalModel` -- natural frequencies, damping, the
modal input matrix :math:`\\mathcal{R}` and the sampled mode shapes
:math:`\\hat{\\mathcal{L}}` -- and a fit report that tells how far to trust it.

:func:`~spatial_hinf.identification.fit_modal` starts from the data alone
(peaks of the complex mode indicator function and a least-squares
frequency-domain fit) and then solves the structured weighted least-squares
problem by Levenberg-Marquardt with the output-local parameters projected out
(variable projection, Golub & Pereyra 1973), so its cost grows linearly with
the number of sensors.
"""

# %%
# The measurement
# ---------------
# :meth:`~spatial_hinf.wafer_stage.WaferStage.measure_frf` simulates the
# paper's identification experiment (Fig. 2, lower right): 8 actuators and 34
# sensors (4 local sensors + a 6 x 5 surface grid) on the free-free plate, whose
# truth has 24 flexible modes. The band ends below the 7th flexible mode, so six
# flexible modes are visible. 1 % complex Gaussian noise is added and its
# variance is recorded with the data. ``SPATIAL_HINF_FAST=1`` uses fewer lines,
# sensors and actuators.
import os

import matplotlib.pyplot as plt
import numpy as np

from spatial_hinf.identification import fit_modal
from spatial_hinf.modal import FrequencyResponse
from spatial_hinf.plotting import COLORS, plot_frf
from spatial_hinf.wafer_stage import WaferStage

FAST = os.environ.get("SPATIAL_HINF_FAST", "") not in ("", "0")
N_LINES = 150 if FAST else 600
N_OUT, N_IN = (12, 4) if FAST else (34, 8)

ws = WaferStage()
full = ws.measure_frf(freq=ws.default_freq(N_LINES), noise=0.01, seed=1)
frf = FrequencyResponse(full.freq, full.H[:, :N_OUT, :N_IN], output_xy=full.output_xy[:N_OUT],
                        input_xy=full.input_xy[:N_IN], variance=full.variance[:, :N_OUT, :N_IN])
print(f"{frf.freq.size} lines from {frf.freq[0]:.0f} to {frf.freq[-1]:.0f} Hz, "
      f"{frf.n_outputs} outputs x {frf.n_inputs} inputs")

# %%
# The fit
# -------
# Six flexible modes, three rigid ones with shapes fixed to ``1, x - x_c,
# y - y_c`` (heave and two tilts), each FRF entry weighted by its measured
# magnitude (``weights="relative"``, the default) so that the
# :math:`1/\omega^2` rigid-body region does not swamp the resonances. Modes above
# the band are absorbed by an upper residual that is *not* part of the model.
fit = fit_modal(frf, n_flex=6, n_rigid=3)
model = fit.model
print(f"converged: {fit.converged} after {fit.iterations} iterations")
print(f"overall relative error: {fit.error:.4f}")
print(f"noise ratio (1 = residual at the noise level): {fit.noise_ratio:.3f}")

# %%
# Reading the fit report
# ----------------------
# ``fit.modes`` has one row per mode. ``contribution`` is how much the overall
# error grows if the mode's term is removed: a mode that contributes nothing is
# not supported by the data. ``energy`` is its share of the fitted response. We
# print the truth beside it (a luxury of the benchmark) and the modal assurance
# criterion (MAC) between fitted and true sampled shapes.
truth = ws.truth_model(sensor_xy=frf.output_xy, actuator_xy=frf.input_xy, n_modes=9)


def mac(a, b):
    return abs(a @ b) ** 2 / ((a @ a) * (b @ b))


print(f"{'mode':>4} {'kind':>8} {'f [Hz]':>9} {'f true':>9} {'zeta %':>7} {'true %':>7} "
      f"{'contrib':>8} {'energy':>7} {'MAC':>7}")
for row in fit.modes:
    i = row.mode
    print(f"{i:>4} {row.kind:>8} {row.freq_hz:9.2f} {truth.freq_hz[i]:9.2f} "
          f"{100 * row.zeta:7.3f} {100 * truth.zeta[i]:7.3f} {row.contribution:8.3f} "
          f"{row.energy:7.3f} {mac(model.L_hat[:, i], truth.L_hat[:, i]):7.4f}")

# %%
# ``noise_ratio`` close to 1 says the residual is as large as the measurement
# noise and no larger: the model explains everything the data can tell.
# ``channel_error`` shows where the fit is worst -- typically sensors near a
# nodal line of a mode, where the response is small and the relative error
# large.
fig, ax = plt.subplots(figsize=(7, 3.2))
im = ax.imshow(fit.channel_error.T, aspect="auto", cmap="viridis")
ax.set_xlabel("output (sensor)")
ax.set_ylabel("input (actuator)")
ax.set_title("relative fit error per channel")
fig.colorbar(im, ax=ax)
fig.tight_layout()

# %%
# Data and model
# --------------
# :func:`~spatial_hinf.plotting.plot_frf` draws the measured data; we overlay the
# identified model (without the upper residual, i.e. what the controller design
# will use) on two channels.
channels = [(0, 0), (N_OUT - 1, 0)]
fig = plot_frf(frf, channels, title="measured FRF (solid) and identified model (dashed)")
H_model = model.frf(frf.freq)
for o, i in channels:
    fig.axes[0].loglog(frf.freq, np.abs(H_model[:, o, i]), "--", lw=1.2,
                       color=COLORS["model"])
fig.axes[0].plot([], [], "--", color=COLORS["model"], label="model (no residual)")
_ = fig.axes[0].legend(loc="lower left", fontsize=8)

# %%
# What the errors tell you
# ------------------------
# Asking for more modes than the band shows is refused up front (the start
# values would have to be invented):
from spatial_hinf.errors import InputError  # noqa: E402

try:
    fit_modal(frf, n_flex=12)
except InputError as exc:
    print("InputError:", exc)

# %%
# A fit without weights (``weights="none"``) is dominated by the large
# low-frequency response of the rigid-body modes: the resonances then get less
# attention and the mode shapes suffer (DESIGN.md measured a MAC of 0.82 for the
# 6th mode with an unweighted LSFD fit). Compare the worst MAC:
if not FAST:
    fit_u = fit_modal(frf, n_flex=6, weights="none")
    macs_w = [mac(model.L_hat[:, i], truth.L_hat[:, i]) for i in range(3, 9)]
    macs_u = [mac(fit_u.model.L_hat[:, i], truth.L_hat[:, i]) for i in range(3, 9)]
    print(f"worst flexible-mode MAC: relative weights {min(macs_w):.4f}, "
          f"no weights {min(macs_u):.4f}")
