"""
The limits of a layout, trajectory-aware feedforward and over-actuation
=======================================================================

Beyond the paper (issue 16). Tutorial 4 compares the global and the local
feedforward; here we ask what *any* force sequence could do on the same truth,
and what is gained by using what a lithography scanner knows in advance -- the
move :math:`r_z(t)` **and** the exposure path :math:`\\rho(t)` -- and by more
actuators.

* :func:`~spatial_hinf.performance_limit` minimises, over every force sequence
  on the truth (all 27 modes), the peak :math:`|e_z(\\rho(t), t)|` (a linear
  program), the peak over time of the wafer RMS error (an SOCP) or its time RMS
  (a QP). No feedforward of any kind -- causal or not -- can do better. The
  programs are posed in deviations from the rigid-body motion, in nanometres,
  and solved by Clarabel in seconds.
* :func:`~spatial_hinf.design_trajectory_feedforward` solves the point program
  on the *design* model (never the truth) and runs on the truth like any other
  design.

Measured on the full study (``spatial-hinf demo``, identified model, 1 % FRF
noise, seed 0, 3000 samples): with 4 actuators the point of interest can be
held *exactly* by some force sequence (limit 0 to 1e-18 m, 16.7 N), the peak
wafer RMS cannot go below 1.376e-7 m (global design: 1.744e-7 m, 1.27 x) and
the time-RMS wafer error not below 3.50e-8 m (global: 4.15e-8 m). The
trajectory-aware design from the identified model reaches 3.4e-8 m peak
:math:`e_z` on the truth, 0.128 x the global design (16.4 N): the identified
modes' error limits it -- the same program on the truth's first nine modes
reaches 2.2e-9 m. With 8 actuators the peak-wafer-RMS limit drops to
1.25e-8 m (6 actuators: 6.7e-8 m). ``benchmarks/limits.py`` repeats this over
seeds 0-9 at two noise levels.
"""

# %%
# A short move on a design model
# -------------------------------
# To keep the tutorial quick we use a 17.5 ms move (the study's is 50 ms) and,
# as design model, the truth's first nine modes with its exact shapes -- once
# alone, once with the exact quasi-static compliance of the 18 modes it omits
# as the ``residual`` term (what :func:`~spatial_hinf.trajectory.upper_residual_field`
# estimates from the identification data in the study).
import os

import matplotlib.pyplot as plt

from spatial_hinf import WaferStage, design_global_feedforward, design_trajectory_feedforward
from spatial_hinf.plotting import COLORS
from spatial_hinf.simulation import (
    control_layout,
    performance_limit,
    point_of_interest,
    point_to_point,
    simulate,
)

FAST = os.environ.get("SPATIAL_HINF_FAST", "") not in ("", "0")
TS = 1e-4

ws = WaferStage()
ref = point_to_point(stroke=2e-4, t_start=0.002, duration=0.025 if FAST else 0.04, Ts=TS)
rho = point_of_interest(ref.t, ws.wafer_center, ws.wafer_radius, period=0.02)


def shapes(xy):
    """The truth's first nine mode shapes (the design model's)."""
    return ws.truth_shapes(xy, 9)


def remainder_of(truth):
    """``rho -> sum_{i >= 9} L_i(rho) R_i / omega_i^2``: the omitted modes, quasi-statically."""
    comp = truth.R[9:] / truth.omega[9:, None] ** 2
    return lambda xy: ws.truth_shapes(xy)[:, 9:] @ comp


# %%
# Designs and limits for 4 and 8 actuators
# ----------------------------------------
# :func:`~spatial_hinf.simulation.control_layout` adds the identification
# actuators and, for each, its nearest sensor. For every layout: the global
# design (eq. 9), the trajectory-aware design and the limits of the layout.
rows = {}
for n_act in (4, 8):
    lay = control_layout(ws, n_act)
    truth = ws.truth_model(sensor_xy=lay["sensor_xy"], actuator_xy=lay["actuator_xy"])
    model = ws.truth_model(sensor_xy=lay["sensor_xy"], actuator_xy=lay["actuator_xy"],
                           n_modes=9)
    kw = {"actuator_xy": lay["actuator_xy"], "sensor_xy": lay["sensor_xy"]}
    glob = design_global_feedforward(model, shapes, ws.wafer)
    traj = design_trajectory_feedforward(model, shapes, ref, rho, domain=ws.wafer,
                                         force_limit=30.0)
    traj_r = design_trajectory_feedforward(model, shapes, ref, rho, domain=ws.wafer,
                                           force_limit=30.0, residual=remainder_of(truth))
    sims = {"global": simulate(glob, ws, ref, rho, **kw),
            "trajectory": simulate(traj, ws, ref, rho, **kw),
            "trajectory + remainder": simulate(traj_r, ws, ref, rho, **kw)}
    # fast mode: the limits over the first 12 ms only -- dropping later samples relaxes
    # the programs, so they stay lower bounds of the full-horizon figures
    lims = {c: performance_limit(ws, ref, rho, criterion=c, horizon=0.012 if FAST else None,
                                 **kw)
            for c in ("peak_ez", "peak_wafer_rms")}
    rows[n_act] = (sims, lims, glob.gamma)
    print(f"{n_act} actuators: gamma {glob.gamma:.3g}")
    for name, s in sims.items():
        print(f"  {name:>22}: peak e_z {s.metrics['peak_ez']:.3e} m, peak wafer RMS "
              f"{s.metrics['peak_wafer_rms']:.3e} m, peak force {s.metrics['peak_force']:.1f} N")
    for c, lim in lims.items():
        print(f"  limit {c}: {lim.value:.3e} m (solved in {lim.solve_time:.1f} s, simulated "
              f"{lim.achieved:.3e} m)")
        # a limit bounds every design from below (up to the solver's tolerance)
        assert all(lim.value <= s.metrics[c] * (1 + 1e-5) + 1e-15 for s in sims.values())

# %%
# The limits beside the designs
# -----------------------------
# The truth differs from the design model only in its 18 unmodelled modes. The
# point program ignoring them leaves tens of nm at the point; given their
# quasi-static compliance it comes within a few nm of the limit (which is 0:
# some force sequence holds the point exactly). The peak wafer RMS limit falls
# steeply with more actuators, and the global design follows it.
fig, axs = plt.subplots(1, 2, figsize=(10, 4))
ns = list(rows)
for ax, c in zip(axs, ("peak_ez", "peak_wafer_rms"), strict=True):
    for name, style in (("global", "o-"), ("trajectory", "o-"),
                        ("trajectory + remainder", "o:")):
        ax.semilogy(ns, [rows[n][0][name].metrics[c] for n in ns], style,
                    color=COLORS[name.split()[0]], label=name)
    ax.semilogy(ns, [max(rows[n][1][c].value, 1e-12) for n in ns], "ks--",
                label="limit (any forces)")
    ax.set(xlabel="control actuators", xticks=ns, ylabel=f"{c} [m]")
    ax.grid(True, which="both", alpha=0.3)
axs[0].legend(fontsize=8)
fig.tight_layout()
plt.show()
