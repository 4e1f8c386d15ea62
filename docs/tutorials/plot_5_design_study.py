"""
A design study: preview length and weights
==========================================

The global feedforward has three design knobs (paper Sec. 4.2 and 5.2):

* the preview :math:`\\tau` in samples (the paper uses 5; :math:`\\tau \\ge 2`,
  the relative degree of the model, makes the problem regular, and smaller
  :math:`\\tau` is solved as a singular, regularised problem);
* the error weight :math:`W_e = \\mathrm{diag}(\\alpha, \\alpha, \\alpha,
  \\alpha, 1, \\ldots)` that emphasises the first modal error entries (the paper:
  :math:`\\alpha = 20`);
* the cut-off of the reference weight :math:`W_{r_0}` (the paper: a 2nd-order
  low-pass :math:`f_1` at 1 kHz; here with the low-frequency boost of
  :func:`~spatial_hinf.plant.reference_weight`).

:func:`~spatial_hinf.sweep.sweep` evaluates a design function over a grid of
these settings -- in-process, on a thread or process pool, or on a
``dask.distributed`` cluster -- and returns a table. A design that fails is
recorded with its error instead of stopping the study.

Note that :math:`\\gamma` is measured in each design's *own* weights, so
gammas of different weightings are not comparable; the peak error at the
point of interest, :math:`e_z`, simulated on the truth, is the common yardstick.
"""

# %%
# Shared set-up
# -------------
# Design model, completed shapes, reference, point of interest and the 100 Hz
# feedback as in tutorial 4; every design is simulated on the truth with
# :func:`~spatial_hinf.simulation.simulate`.
import itertools
import os
from concurrent.futures import ThreadPoolExecutor

import matplotlib.pyplot as plt
import matplotlib.ticker as ticker
import numpy as np

from spatial_hinf.feedforward import design_global_feedforward
from spatial_hinf.plant import reference_weight
from spatial_hinf.shapes import complete_shapes
from spatial_hinf.simulation import feedback_controller, point_of_interest, point_to_point, simulate
from spatial_hinf.spatial import Rectangle
from spatial_hinf.sweep import sweep
from spatial_hinf.wafer_stage import WaferStage

FAST = os.environ.get("SPATIAL_HINF_FAST", "") not in ("", "0")
TS = 1e-4
GRID = ({"tau": [5], "alpha": [20.0], "fc": [1000.0]} if FAST else
        {"tau": [2, 3, 5, 8], "alpha": [1.0, 20.0, 100.0], "fc": [500.0, 1000.0, 2000.0]})

ws = WaferStage()
model = ws.truth_model(actuator_xy=ws.local_actuator_xy, n_modes=9)
shapes = complete_shapes(model, domain=Rectangle(0.0, 0.0, ws.lx, ws.ly))
ref = point_to_point(stroke=1e-3, Ts=TS, duration=0.07 if FAST else 0.12)
rho = point_of_interest(ref.t, ws.wafer_center, ws.wafer_radius)
feedback = feedback_controller(model, ws.local_sensor_xy, TS)
predictor = model.select(outputs=range(4))


# %%
# The design function
# -------------------
# One grid point = one certified global design plus one closed-loop simulation
# on the truth. It returns
# a dict, whose items become the columns of the table.
def design_point(tau: int, alpha: float, fc: float) -> dict:
    W_e = np.diag([alpha] * 4 + [1.0] * (model.n_modes - 4))
    W_r0 = reference_weight(fc, 300.0, 1.0, 2)   # the default boost, cut-off fc
    d = design_global_feedforward(model, shapes, ws.wafer, tau=tau, Ts=TS, W_e=W_e,
                                  W_r0=W_r0)
    sim = simulate(d, ws, ref, rho, feedback=feedback, predictor=predictor)
    return {"gamma": d.gamma, "dc_error": d.dc_error, "peak_ez_nm": 1e9 * sim.metrics["peak_ez"],
            "wafer_rms_nm": 1e9 * sim.metrics["rms_wafer"], "certified": d.certificate.ok}


# %%
# Run the study
# -------------
# With ``executor=None`` the points run one after the other in this process.
# Here the full study uses two threads; on a cluster pass
# ``dask.distributed.Client(...)`` (or its ``get_executor()``) instead. One
# deliberately invalid point (``tau = -1``) shows how failures are reported.
# (Passing the dict ``GRID`` itself means the same Cartesian product.)
points = [dict(zip(GRID, combo, strict=True)) for combo in itertools.product(*GRID.values())]
points.append({"tau": -1, "alpha": 20.0, "fc": 1000.0})
if FAST:
    result = sweep(design_point, points)
else:
    with ThreadPoolExecutor(max_workers=2) as pool:
        result = sweep(design_point, points, executor=pool)
print(f"{len(result)} designs in {result.wall_time:.1f} s ({result.executor}), "
      f"{len(result.failures)} failed")
for f in result.failures:
    msg = f["error"] if len(f["error"]) <= 110 else f["error"][:107] + "..."
    print(f"  tau={f['tau']}, alpha={f['alpha']:g}, fc={f['fc']:g}: {msg}")

# %%
# The table (a :class:`pandas.DataFrame` via ``to_dataframe()``):
df = result.to_dataframe()
ok = df[df["ok"]]
print(ok[["tau", "alpha", "fc", "gamma", "dc_error", "peak_ez_nm", "wafer_rms_nm", "wall_time"]]
      .to_string(index=False, float_format=lambda v: f"{v:.4g}"))

# %%
# Trade-offs
# ----------
# Left: more preview always helps, with diminishing returns once the preview
# covers the relative degree and the sampling-zero delay. Right: the peak error
# against gamma for every design -- within one weighting (one colour), a lower
# gamma means a lower error; across weightings the error, not gamma, decides.
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
for (alpha, fc), grp in ok.groupby(["alpha", "fc"]):
    grp = grp.sort_values("tau")
    ax1.plot(grp["tau"], grp["peak_ez_nm"], "o-", label=f"alpha={alpha:g}, fc={fc:g} Hz")
    ax2.plot(grp["gamma"], grp["peak_ez_nm"], "o", label=f"alpha={alpha:g}, fc={fc:g} Hz")
ax1.set_xlabel(r"preview $\tau$ [samples]")
ax1.set_ylabel(r"peak $|e_z|$ [nm]")
ax1.set_yscale("log")
ax2.set_xlabel(r"certified $\gamma$ (own weights)")
ax2.set_ylabel(r"peak $|e_z|$ [nm]")
ax2.set_xscale("log")
ax2.set_yscale("log")
plain = ticker.FuncFormatter(lambda v, _: f"{v:g}")
for axis in (ax1.yaxis, ax2.xaxis, ax2.yaxis):
    axis.set_major_formatter(plain)
    axis.set_minor_locator(ticker.LogLocator(subs=(2.0, 5.0)))
    axis.set_minor_formatter(plain)
for ax in (ax1, ax2):
    ax.grid(True, which="both", alpha=0.3)
ax1.legend(fontsize=7)
fig.tight_layout()

if len(ok):
    best = ok.loc[ok["peak_ez_nm"].idxmin()]
    print(f"best design: tau={best['tau']}, alpha={best['alpha']:g}, fc={best['fc']:g} Hz "
          f"-> peak e_z {best['peak_ez_nm']:.2f} nm (gamma {best['gamma']:.3g})")

# %%
# The failures are part of the result: the table says which settings the
# synthesis refused and why (a :class:`~spatial_hinf.errors.CertificateError`
# means a solver claimed a bound that the independent check did not confirm --
# the design was rejected, not returned). Group them by error type:
if len(result.failures):
    kinds = df[~df["ok"]]["error"].str.split(":").str[0]
    print(kinds.value_counts().to_string())
