"""
Mode shapes on the whole wafer and the spatial norm (Lemma 1)
=============================================================

The global feedforward of the paper penalises the error on the *whole* wafer,
not at the four sensors. That needs two things this tutorial builds:

1. **Continuous mode shapes** :math:`\\mathcal{L}(\\rho)` (paper eq. 3) from
   the shapes :math:`\\hat{\\mathcal{L}}` sampled at the sensors (eq. 4):
   identification step I2 of Sec. 3.2, :func:`~spatial_hinf.shapes.complete_shapes`.
2. **The spatial Gram matrix** :math:`\\Upsilon = \\int_{\\mathcal{D}}
   \\mathcal{L}^\\top \\mathcal{L}\\, d\\rho` of eq. (6) over the wafer disc
   :math:`\\mathcal{D}` and its Cholesky factor :math:`\\tilde{\\mathcal{L}}`,
   :func:`~spatial_hinf.spatial.spatial_gram` and
   :func:`~spatial_hinf.spatial.spatial_factor`.

Lemma 1 then says that the spatial induced norm of
:math:`T(\\rho) = \\mathcal{L}(\\rho)\\, T_\\eta` equals the ordinary
H-infinity norm of :math:`\\tilde{\\mathcal{L}}\\, T_\\eta`. We check that
numerically for the error a plain rigid-body (mass) feedforward leaves on the
wafer.
"""

# %%
# Set-up
# ------
# The benchmark :class:`~spatial_hinf.wafer_stage.WaferStage` is the paper's
# Fig. 2 plate. We start from its sampled mode shapes on the 34 identification
# sensors (3 rigid-body + 6 flexible modes) and add 2 % noise to the flexible
# columns, as an identification (tutorial 1) would deliver them.
# ``SPATIAL_HINF_FAST=1`` shrinks the grids so the test suite runs this quickly.
import dataclasses
import os

import matplotlib.pyplot as plt
import numpy as np

from spatial_hinf.shapes import complete_shapes
from spatial_hinf.spatial import Rectangle, spatial_factor, spatial_gram, spatial_norm
from spatial_hinf.wafer_stage import WaferStage

FAST = os.environ.get("SPATIAL_HINF_FAST", "") not in ("", "0")
N_QUAD = 16 if FAST else 48          # Gauss points per direction on the disc
N_CHECK = 60 if FAST else 200        # trapezoid points per direction for the direct check
N_FREQ = 150 if FAST else 1500       # frequency lines of the Lemma 1 check

ws = WaferStage()
model = ws.model(n_flex=6)
rng = np.random.default_rng(0)
L_noisy = model.L_hat.copy()
L_noisy[:, 3:] += 0.02 * np.abs(L_noisy[:, 3:]).max(axis=0) * rng.standard_normal(
    L_noisy[:, 3:].shape)
measured = dataclasses.replace(model, L_hat=L_noisy)
print(f"{measured.n_outputs} sensors, {measured.n_modes} modes "
      f"({measured.n_rigid} rigid), flexible modes at "
      + ", ".join(f"{f:.0f}" for f in measured.freq_hz[3:]) + " Hz")

# %%
# Step I2: complete the shapes
# ----------------------------
# ``method="best"`` fits every flexible mode twice -- a smoothed thin-plate
# spline with the smoothing chosen by generalised cross-validation (Wahba &
# Wendelberger 1980) and a regression on free-free Euler-Bernoulli beam
# products -- and keeps the one with the smaller leave-one-out error. Rigid-body
# shapes stay exactly affine. The report says what was chosen per mode.
plate = Rectangle(0.0, 0.0, ws.lx, ws.ly)
shapes = complete_shapes(measured, method="best", domain=plate)
print(shapes.report_table())

# %%
# How good is the completion away from the sensors? Compare with the truth's
# shapes on the wafer (relative RMS error per mode).
pts, _ = ws.wafer.quadrature("gauss", N_QUAD)
L_fit, L_true = shapes(pts), ws.truth_shapes(pts, 9)
rel = np.linalg.norm(L_fit - L_true, axis=0) / np.linalg.norm(L_true, axis=0)
for j, e in enumerate(rel):
    print(f"mode {j}: {shapes.methods[j]:>6}, relative error on the wafer {100 * e:5.2f} %")

# %%
# The 2nd and 6th flexible modes, as in paper Fig. 9 (wafer outlined, sensors
# marked):
fig = shapes.plot([4, 8], wafer=ws.wafer, n=41 if FAST else 121, ncols=2,
                  fig=plt.figure(figsize=(10, 4.2)))

# %%
# The spatial Gram matrix and Lemma 1's factor
# --------------------------------------------
# :math:`\Upsilon` (eq. 6) over the wafer disc with Gauss quadrature (radius:
# Gauss-Legendre, angle: periodic trapezoid), and the paper's 2-D trapezoid rule
# for comparison. The factor :math:`\tilde{\mathcal{L}}` is upper triangular with
# :math:`\tilde{\mathcal{L}}^\top\tilde{\mathcal{L}} = \Upsilon`.
U_gauss = spatial_gram(shapes, ws.wafer, quadrature="gauss", n=N_QUAD)
U_trap = spatial_gram(shapes, ws.wafer, quadrature="trapezoid", n=4 * N_QUAD)
print("relative difference Gauss vs trapezoid:",
      f"{np.linalg.norm(U_gauss - U_trap) / np.linalg.norm(U_gauss):.2e}")
Lt = spatial_factor(U_gauss)
assert np.allclose(Lt.T @ Lt, U_gauss) and np.allclose(Lt, np.triu(Lt))
print("Upsilon diagonal (each mode's squared spatial norm on the wafer):")
print(np.array2string(np.diag(U_gauss), precision=3, floatmode="unique", max_line_width=90,
                      formatter={"float_kind": lambda v: f"{v:.3e}"}))

# %%
# A first check: for any modal vector :math:`e_\eta`, the spatial norm of the
# surface :math:`\mathcal{L}(\rho) e_\eta` (integrated directly, on an
# independent trapezoid grid) equals :math:`\|\tilde{\mathcal{L}} e_\eta\|_2`.
e_eta = rng.standard_normal((9, 5))
direct = spatial_norm(lambda xy: shapes(xy) @ e_eta, ws.wafer, quadrature="trapezoid",
                      n=N_CHECK)
print(f"direct {direct:.6e}   ||Lt e||_F {np.linalg.norm(Lt @ e_eta):.6e}")

# %%
# Lemma 1 for a dynamic error
# ---------------------------
# A rigid-body feedforward -- the force :math:`m\, \ddot r_z` shared by the four
# corner actuators -- moves the heave mode perfectly but excites bending. With
# the reference shaped by the paper's 2nd-order 1 kHz low-pass :math:`f_1`, the
# modal error is
#
# .. math::
#
#    T_\eta(j\omega) = \bigl(E_0 - G_\eta(j\omega)\, b\, m (j\omega)^2\bigr)
#    f_1(j\omega), \qquad G_\eta = (\Omega^2 - \omega^2 I + j\omega D_m)^{-1} R,
#
# and the wafer error is :math:`T(\rho) = \mathcal{L}(\rho) T_\eta`. Lemma 1:
# :math:`\sup_\omega \|T(\rho, j\omega)\|_{2(\mathcal{D})} =
# \|\tilde{\mathcal{L}} T_\eta\|_\infty`. Left: direct integration over the wafer
# at every frequency; right side: the factor. They agree to quadrature accuracy.
local = ws.truth_model(sensor_xy=ws.local_sensor_xy, actuator_xy=ws.local_actuator_xy,
                       n_modes=9)
freq = np.logspace(1, np.log10(3000), N_FREQ)
w = 2 * np.pi * freq
G_eta = np.linalg.solve(
    np.diag(local.omega ** 2)[None] - (w ** 2)[:, None, None] * np.eye(9)[None]
    + 1j * w[:, None, None] * local.damping_matrix[None], np.broadcast_to(local.R, (w.size, 9, 4)))
b = np.full((4, 1), 1.0 / 4)
wc = 2 * np.pi * 1000.0
f1 = wc ** 2 / ((1j * w) ** 2 + 2 * 0.7 * wc * 1j * w + wc ** 2)
E0 = np.zeros((9, 1))
E0[0] = 1.0
T_eta = (E0[None] - G_eta @ b * ws.plate.mass * (1j * w)[:, None, None] ** 2) * f1[:, None, None]

pts_c, wts_c = ws.wafer.quadrature("trapezoid", N_CHECK)
S = np.sqrt(wts_c)[:, None] * shapes(pts_c)            # sqrt(w_q) L(rho_q)
direct_f = np.linalg.norm(S @ T_eta, axis=(1, 2))       # one input: 2-norm of a vector
lemma_f = np.linalg.norm(Lt @ T_eta, axis=(1, 2))
print(f"sup over frequency: direct {direct_f.max():.5e}, Lemma 1 {lemma_f.max():.5e}, "
      f"relative difference {abs(direct_f.max() - lemma_f.max()) / lemma_f.max():.1e}")
assert abs(direct_f.max() - lemma_f.max()) <= 2e-2 * lemma_f.max()

# what the four local sensors see of the same error (the local design's view)
L_loc = local.L_hat
sensors_f = np.linalg.norm(L_loc @ T_eta, axis=(1, 2)) / 2   # RMS over 4 sensors x area 1

fig, ax = plt.subplots(figsize=(8, 4))
ax.loglog(freq, lemma_f, lw=2, label=r"$|\tilde{\mathcal{L}}\,T_\eta|$ (Lemma 1)")
ax.loglog(freq, direct_f, "--", lw=1.2, color="k",
          label=r"$\|\mathcal{L}(\rho)T_\eta\|_{2(\mathcal{D})}$ (direct quadrature)")
ax.loglog(freq, sensors_f * np.sqrt(ws.wafer.area), ":", lw=1.5,
          label="RMS at the 4 local sensors x sqrt(wafer area)")
ax.set_xlabel("frequency [Hz]")
ax.set_ylabel("spatial error gain [m per m of reference]")
ax.set_title("Error of a rigid-body feedforward on the wafer")
ax.grid(True, which="both", alpha=0.3)
ax.legend(fontsize=8)
fig.tight_layout()

# %%
# Note that the local sensors see a different error than the wafer: the global
# design of tutorial 4 minimises the wafer's (Lemma 1) measure directly.
# A degenerate domain is caught: a shape that vanishes on the domain, or modes
# that are linearly dependent there, make :math:`\Upsilon` singular and
# :func:`~spatial_hinf.spatial.spatial_factor` raises
# :class:`~spatial_hinf.errors.RankDeficientError` naming the modes.
from spatial_hinf.errors import RankDeficientError  # noqa: E402

U_bad = U_gauss.copy()
U_bad[:, 1] = U_bad[1, :] = 0.0
try:
    spatial_factor(U_bad)
except RankDeficientError as exc:
    print("RankDeficientError:", exc)
