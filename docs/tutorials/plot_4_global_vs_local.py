"""
Global vs local preview feedforward on the wafer stage
======================================================

The paper's study (Sec. 5.2): the stage must move the wafer up in z by a
fourth-order point-to-point motion and keep the *point of interest*
:math:`\\rho(t)` -- which sweeps back and forth over the wafer -- on the
reference, :math:`e_z(t) = r_z(t) - z(\\rho(t), t)`.

* The **local** design (the baseline) makes the four position sensors near the
  corners track the reference: :math:`\\bar{\\mathcal{L}} = \\mathcal{L}(\\bar\\rho)`
  at the sensors, :math:`W_r = f_1 I_4`, :math:`W_e = I_4`. The flexible modes
  are free to do what they like in between.
* The **global** design minimises the spatial norm of the error over the
  whole wafer: by Lemma 1 the H-infinity problem of eq. (9) with the factor
  :math:`\\tilde{\\mathcal{L}}` of the wafer's Gram matrix (eq. 6) and
  :math:`W_e = \\mathrm{diag}(20, 20, 20, 20, 1, \\ldots)`.

Both are preview controllers: they see the reference :math:`\\tau = 5`
samples ahead at 10 kHz. Both are certified (tutorial 3).
"""

# %%
# Design model and mode shapes
# ----------------------------
# The design model has 3 rigid-body and 6 flexible modes on the four control
# actuators; the truth it will be tested on has 24 flexible modes. Its shapes
# are completed from the 34 identification sensors (tutorial 2).
import os

import matplotlib.pyplot as plt
import numpy as np

from spatial_hinf.errors import InfeasibleError, SolverError
from spatial_hinf.feedforward import design_global_feedforward, design_local_feedforward
from spatial_hinf.plotting import COLORS
from spatial_hinf.shapes import complete_shapes
from spatial_hinf.simulation import (
    RigidBodyFeedforward,
    feedback_controller,
    physical_floor,
    point_of_interest,
    point_to_point,
    simulate,
)
from spatial_hinf.spatial import Rectangle
from spatial_hinf.wafer_stage import WaferStage

FAST = os.environ.get("SPATIAL_HINF_FAST", "") not in ("", "0")
TS, TAU = 1e-4, 5
DURATION = 0.08 if FAST else 0.15     # simulated time [s]

ws = WaferStage()
model = ws.truth_model(actuator_xy=ws.local_actuator_xy, n_modes=9)
shapes = complete_shapes(model, domain=Rectangle(0.0, 0.0, ws.lx, ws.ly))
print(f"design model: {model.n_modes} modes, {model.n_inputs} actuators, "
      f"{model.n_outputs} sensors; flexible modes "
      + ", ".join(f"{f:.0f}" for f in model.freq_hz[3:]) + " Hz")

# %%
# The two designs
# ---------------
# ``method="fast"`` exploits that the controller measures the reference
# itself (a disturbance-feedforward problem, one Riccati equation per gamma
# level); ``"lmi"`` and ``"riccati"`` give the same optimum through the generic
# engine (which detects the same structure and uses one Lyapunov matrix). The
# default reference weight is the paper's 1 kHz low-pass times a low-frequency
# boost, so that the design cannot trade static accuracy for a lower peak
# (DESIGN.md section 7, trap 4); ``dc_error`` confirms it.
glob = design_global_feedforward(model, shapes, ws.wafer, tau=TAU, Ts=TS)


try:
    loc = design_local_feedforward(model, ws.local_sensor_xy, tau=TAU, Ts=TS)
except (SolverError, InfeasibleError) as exc:
    # the synthesis refused rather than return an uncertified controller
    print(f"local H-infinity design failed ({type(exc).__name__}: {exc});\n"
          "using the rigid-body (mass) feedforward as the local baseline")
    loc = RigidBodyFeedforward(model, TS)
for d in (glob, loc):
    if not hasattr(d, "certificate"):
        continue
    c = d.certificate
    print(f"{d.kind:>6}: gamma {d.gamma:.4g}, DC error {d.dc_error:.1e}, "
          f"certificate ok={c.ok} (spectral radius {c.spectral_bound:.6f}), "
          f"{d.K.nstates} controller states, {d.wall_time:.1f} s")

# %%
# The move, the point of interest and the feedback
# ------------------------------------------------
# A 1 mm fourth-order (snap-limited) point-to-point move in z
# (:func:`~spatial_hinf.simulation.point_to_point`, paper Fig. 10), and a point
# of interest that sweeps back and forth over the wafer
# (:func:`~spatial_hinf.simulation.point_of_interest`). As in the paper, a
# stabilising feedback of about 100 Hz bandwidth acts on the four local sensors;
# it acts on the error with respect to the model-predicted sensor outputs, so it
# leaves the feedforward alone and only counteracts drift.
ref = point_to_point(stroke=1e-3, Ts=TS, duration=DURATION)
rho = point_of_interest(ref.t, ws.wafer_center, ws.wafer_radius, wafer=ws.wafer)
fb = feedback_controller(model, ws.local_sensor_xy, TS)
predictor = model.select(outputs=range(4))      # the 4 local sensors come first

fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 4.5))
ax1.plot(1e3 * ref.t, 1e3 * ref.r, "k")
ax1.set_ylabel(r"$r_z$ [mm]")
ax1.set_title("reference and point of interest (cf. paper Fig. 10)")
ax2.plot(1e3 * ref.t, 1e3 * (rho[:, 0] - ws.wafer_center[0]), label="x - x_c")
ax2.plot(1e3 * ref.t, 1e3 * (rho[:, 1] - ws.wafer_center[1]), label="y - y_c")
ax2.set_ylabel(r"$\rho(t)$ [mm]")
ax2.set_xlabel("time [ms]")
ax2.legend(fontsize=8)
for ax in (ax1, ax2):
    ax.grid(True, alpha=0.3)
fig.tight_layout()

# %%
# Simulation on the truth
# -----------------------
# :func:`~spatial_hinf.simulation.simulate` runs the truth -- all 27 modes of the
# plate, not the 9 of the design model -- at 10 kHz and evaluates the surface
# with the truth's own mode shapes,
# :math:`e_z(t) = r_z(t) - \mathcal{L}_{\mathrm{truth}}(\rho(t))\,\eta(t)`.
# :func:`~spatial_hinf.simulation.physical_floor` is the quasi-static bound no
# LTI feedforward can beat with these four corner actuators (DESIGN.md
# section 9): while the stage accelerates, the plate must bend.
sims = {kind: simulate(d, ws, ref, rho, feedback=fb, predictor=predictor)
        for kind, d in (("global", glob), ("local", loc))}
floor = physical_floor(ws, ref, rho)
for kind, sim in sims.items():
    m = sim.metrics
    print(f"{kind:>6}: peak e_z {1e9 * m['peak_ez']:8.2f} nm, RMS e_z {1e9 * m['rms_ez']:7.2f} nm, "
          f"peak local-sensor error {1e9 * m['peak_local']:8.2f} nm, "
          f"wafer RMS {1e9 * m['rms_wafer']:7.2f} nm")
ratio = sims["global"].metrics["peak_ez"] / sims["local"].metrics["peak_ez"]
floor_ratio = floor["peak_ez"] / sims["local"].metrics["peak_ez"]
print(f"global / local peak e_z: {ratio:.3f}   (physical floor / local: {floor_ratio:.3f})")

# %%
# Errors at the local sensors (cf. paper Fig. 11): this is what the local
# design optimises, and where it looks best.
fig, axes = plt.subplots(2, 2, sharex=True, sharey=True, figsize=(9, 5))
for k, ax in enumerate(axes.ravel()):
    for kind in ("local", "global"):
        ax.plot(1e3 * ref.t, 1e9 * sims[kind].e_local[:, k], color=COLORS[kind], lw=0.9,
                label=kind)
    ax.set_title(f"sensor y{k + 1}", fontsize=9)
    ax.grid(True, alpha=0.3)
for ax in axes[1]:
    ax.set_xlabel("time [ms]")
for ax in axes[:, 0]:
    ax.set_ylabel("error [nm]")
axes[0, 0].legend(fontsize=8)
fig.tight_layout()

# %%
# The error at the moving point of interest (cf. paper Fig. 12) and the RMS
# error over the whole wafer: here the global design wins, because it never
# assumed where :math:`\rho(t)` would be. The dotted line is the physical floor.
fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
for kind in ("local", "global"):
    sim = sims[kind]
    ax1.plot(1e3 * ref.t, 1e9 * sim.e_z, color=COLORS[kind], lw=1.1,
             label=f"{kind}: peak {1e9 * sim.metrics['peak_ez']:.1f} nm")
    ax2.plot(1e3 * ref.t, 1e9 * sim.rms_wafer, color=COLORS[kind], lw=1.1, label=kind)
ax1.plot(1e3 * ref.t, 1e9 * floor["e_z"], "k:", lw=1, label="quasi-static floor")
ax1.set_ylabel(r"$e_z(\rho(t), t)$ [nm]")
ax1.set_title(f"error at the point of interest (global / local = {ratio:.2f})")
ax2.set_ylabel("wafer RMS error [nm]")
ax2.set_xlabel("time [ms]")
for ax in (ax1, ax2):
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
fig.tight_layout()

# %%
# Which modes make the error? ``mode_contrib`` holds each truth mode's share
# :math:`\mathcal{L}_i(\rho(t))\,\eta_i(t)` along the path (flexible modes
# numbered from 1). The modes beyond the design model's six contribute little:
# the 3 + 6 mode design model suffices.
nr = 3
for kind, sim in sims.items():
    peaks = np.abs(sim.mode_contrib[:, nr:]).max(axis=0)
    top = np.argsort(peaks)[::-1][:4]
    print(f"{kind:>6}: largest flexible contributions "
          + ", ".join(f"flexible mode {i + 1} ({1e9 * peaks[i]:.1f} nm)" for i in top))

# %%
# The whole study in one call
# ---------------------------
# Everything above, starting from a *noisy measurement* instead of the exact
# design model (identification, shape completion, both designs, the closed-loop
# runs, the floor, the paper's Figs. 8-12 and a Markdown report), is what
# ``spatial-hinf demo --out DIR`` (``make demo``) runs.
