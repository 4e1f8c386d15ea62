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
from spatial_hinf.spatial import Rectangle
from spatial_hinf.wafer_stage import WaferStage

FAST = os.environ.get("SPATIAL_HINF_FAST", "") not in ("", "0")
TS, TAU = 1e-4, 5
T_END = 0.03 if FAST else 0.06         # simulated time [s]
N_TRUTH_FLEX = 12 if FAST else 24       # flexible modes of the truth used in the simulation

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
# engine. The default reference weight is the paper's 1 kHz low-pass times a
# low-frequency boost, so that the design cannot trade static accuracy for a
# lower peak (DESIGN.md section 7, trap 4); ``dc_error`` confirms it.
glob = design_global_feedforward(model, shapes, ws.wafer, tau=TAU, Ts=TS)


class RigidBodyFeedforward:
    """The classical local baseline: mass feedforward ``u = R_rig^+ [a_z; 0; 0]``."""

    kind = "local"

    def __init__(self, model):
        self.T = np.linalg.pinv(model.R[:model.n_rigid])

    def apply(self, r):
        a = np.gradient(np.gradient(np.asarray(r, dtype=float), TS), TS)
        return np.outer(a, self.T[:, 0])


try:
    loc = design_local_feedforward(model, ws.local_sensor_xy, tau=TAU, Ts=TS)
except (SolverError, InfeasibleError) as exc:
    # the synthesis refused rather than return an uncertified controller
    print(f"local H-infinity design failed ({type(exc).__name__}: {exc});\n"
          "using the rigid-body (mass) feedforward as the local baseline")
    loc = RigidBodyFeedforward(model)
for d in (glob, loc):
    if not hasattr(d, "certificate"):
        continue
    c = d.certificate
    print(f"{d.kind:>6}: gamma {d.gamma:.4f}, DC error {d.dc_error:.1e}, "
          f"certificate ok={c.ok} (spectral radius {c.spectral_bound:.6f}), "
          f"{d.K.nstates} controller states, {d.wall_time:.1f} s")

# %%
# The move and the point of interest
# ----------------------------------
# A 1 mm fourth-order point-to-point move in z in 15 ms (a polynomial with
# continuous snap), and a point of interest that sweeps over the wafer's
# diameter along x every 20 ms.
t = np.arange(int(round(T_END / TS))) * TS
T_MOVE = 0.015
s = np.clip(t / T_MOVE, 0.0, 1.0)
r_z = 1e-3 * (35 * s ** 4 - 84 * s ** 5 + 70 * s ** 6 - 20 * s ** 7)
xc, yc = ws.wafer_center
rho_t = np.column_stack([xc + 0.9 * ws.wafer_radius * np.sin(2 * np.pi * t / 0.02),
                         np.full_like(t, yc)])

# %%
# Simulation on the truth
# -----------------------
# The forces of each design drive the truth (ZOH at 10 kHz, modal outputs), and
# the surface is evaluated with the truth's own mode shapes:
# :math:`z(\rho, t) = \mathcal{L}_{\mathrm{truth}}(\rho)\, \eta(t)`. No feedback
# is closed here: this isolates what the feedforward does (DESIGN.md section 9
# discusses the physical floor no LTI feedforward can beat).
truth = ws.truth_model(sensor_xy=ws.local_sensor_xy, actuator_xy=ws.local_actuator_xy,
                       n_modes=3 + N_TRUTH_FLEX)
G = truth.discretize(TS, outputs="modal")
Ad, Bd = np.asarray(G.A), np.asarray(G.B)
n_m = truth.n_modes


def simulate(design):
    """Modal trajectory eta(t) of the truth under the design's feedforward forces."""
    u = design.apply(r_z)
    x = np.zeros(Ad.shape[0])
    eta = np.empty((t.size, n_m))
    for k in range(t.size):
        eta[k] = x[:n_m]
        x = Ad @ x + Bd @ u[k]
    return eta, u


L_poi = ws.truth_shapes(rho_t, n_m)                      # L(rho(t)) for every sample
L_sens = ws.truth_shapes(ws.local_sensor_xy, n_m)
runs = {}
for d in (glob, loc):
    eta, u = simulate(d)
    e_z = r_z - np.einsum("km,km->k", L_poi, eta)
    e_sensors = r_z[:, None] - eta @ L_sens.T
    runs[d.kind] = {"e_z": e_z, "e_sensors": e_sensors, "u": u}
    print(f"{d.kind:>6}: peak |e_z| on the wafer {1e9 * abs(e_z).max():8.2f} nm, "
          f"peak sensor error {1e9 * abs(e_sensors).max():8.2f} nm")
ratio = abs(runs["global"]["e_z"]).max() / abs(runs["local"]["e_z"]).max()
print(f"global / local peak e_z: {ratio:.3f}")

# %%
# Errors at the local sensors (cf. paper Fig. 11): the local design is at its
# best here -- this is what it optimises.
fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
axes[0].plot(1e3 * t, 1e3 * r_z, color="k", lw=1)
axes[0].set_ylabel(r"$r_z$ [mm]")
axes[0].set_title("reference and errors at the four local sensors")
for kind in ("local", "global"):
    e = runs[kind]["e_sensors"]
    for j in range(e.shape[1]):
        axes[1].plot(1e3 * t, 1e9 * e[:, j], color=COLORS[kind], lw=0.8,
                     label=kind if j == 0 else None)
axes[1].set_ylabel("sensor error [nm]")
axes[1].set_xlabel("time [ms]")
axes[1].legend(fontsize=8)
for ax in axes:
    ax.grid(True, alpha=0.3)
fig.tight_layout()

# %%
# The error at the moving point of interest (cf. paper Fig. 12): here the
# global design wins, because it never assumed where :math:`\rho(t)` would be.
fig, ax = plt.subplots(figsize=(8, 3.6))
for kind in ("local", "global"):
    ax.plot(1e3 * t, 1e9 * runs[kind]["e_z"], color=COLORS[kind], lw=1.2,
            label=f"{kind}: peak {1e9 * abs(runs[kind]['e_z']).max():.1f} nm")
ax.set_xlabel("time [ms]")
ax.set_ylabel(r"$e_z(\rho(t), t)$ [nm]")
ax.set_title(f"error at the point of interest (global / local = {ratio:.2f})")
ax.grid(True, alpha=0.3)
ax.legend(fontsize=8)
fig.tight_layout()

# %%
# Where on the wafer?
# -------------------
# The peak error over time at every point of the wafer, for both designs. The
# local design is accurate near the corners (outside the wafer) and bends in
# between; the global design spreads its error evenly over the disc.
n_grid = 21 if FAST else 51
gx = np.linspace(xc - ws.wafer_radius, xc + ws.wafer_radius, n_grid)
gy = np.linspace(yc - ws.wafer_radius, yc + ws.wafer_radius, n_grid)
XX, YY = np.meshgrid(gx, gy, indexing="xy")
pts = np.column_stack([XX.ravel(), YY.ravel()])
inside = ws.wafer.contains(pts)
L_grid = ws.truth_shapes(pts[inside], n_m)
fig, axes = plt.subplots(1, 2, figsize=(9, 3.8), sharey=True)
peaks = {}
for kind in ("local", "global"):
    eta, _ = simulate(glob if kind == "global" else loc)
    err = np.abs(r_z[:, None] - eta @ L_grid.T).max(axis=0)
    peaks[kind] = np.full(pts.shape[0], np.nan)
    peaks[kind][inside] = 1e9 * err
vmax = max(np.nanmax(p) for p in peaks.values())
for ax, kind in zip(axes, ("local", "global"), strict=True):
    im = ax.pcolormesh(gx, gy, peaks[kind].reshape(XX.shape), vmin=0, vmax=vmax,
                       cmap="magma", shading="auto")
    ax.set_aspect("equal")
    ax.set_title(f"{kind}: max_t |e(rho, t)|")
    ax.set_xlabel("x [m]")
axes[0].set_ylabel("y [m]")
_ = fig.colorbar(im, ax=axes, label="nm")
