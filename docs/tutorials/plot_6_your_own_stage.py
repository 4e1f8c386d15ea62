"""
Your own stage: measured data in, a controller out
==================================================

The other tutorials run the library's own benchmark. A stage of your own arrives as
files: FRFs from an analyser (UFF/UNV dataset 58, a MATLAB ``.mat`` file or CSV), or
raw time records of forces and sensor signals. This tutorial builds both from the
benchmark (so it runs offline), takes each through a configuration file to a
certified global controller (paper Sec. 4-5), and exports that controller for a
real-time target.

* :func:`~spatial_hinf.io.write_frf` / :func:`~spatial_hinf.io.read_frf`: an
  accelerance UFF file, as an analyser writes it, read back as receptance;
* :func:`~spatial_hinf.estimate.estimate_frf`: the MIMO H1 estimate from time
  records, with a variance from the residual spectra;
* :func:`~spatial_hinf.config.run_config` (``spatial-hinf study CONFIG.toml``): the
  study of a configured stage;
* :meth:`~spatial_hinf.feedforward.FeedforwardDesign.export`: every block as discrete
  state space, with a test vector.

Reading UFF needs the optional extra: ``pip install "spatial-hinf[io]"``.
"""

# %%
# An FRF file, as an analyser writes it
# -------------------------------------
# The benchmark's identification layout (34 sensors, 8 actuators) measured with 1 %
# noise, written as accelerance (``(j w)^2 H``, UFF ordinate type 12) in ASCII UFF58
# with the node coordinates (dataset 2411). :func:`~spatial_hinf.io.read_frf` sees the
# quantity in the file and converts back to receptance.
import os
import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import scipy.signal

import spatial_hinf as sh
from spatial_hinf.config import load_config, run_config, write_benchmark_config

FAST = os.environ.get("SPATIAL_HINF_FAST") == "1"
ws = sh.WaferStage()
frf = ws.measure_frf(ws.default_freq(600 if FAST else 2400), noise=0.01, seed=0)
uff = sh.write_frf(frf, "stage.uff", response="acceleration")
back = sh.read_frf(uff)
print(f"{uff}: {back.n_outputs} outputs x {back.n_inputs} inputs, {back.freq.size} lines; "
      f"max relative difference {np.max(np.abs(back.H - frf.H) / np.abs(frf.H)):.1e} "
      "(ASCII UFF keeps 6 digits of the frequency axis)")

# %%
# Time records instead
# --------------------
# Eight independent, high-passed random forces (no force below 100 Hz keeps the free
# plate's rigid-body motion stationary) drive the truth; the sensors get 1 % noise.
# Each mode is simulated exactly under a zero-order hold; ``hold="zoh"`` divides the
# hold out of the estimate, so it approximates the continuous plant of eq. (2).
fs, nperseg = 1e4, 2048 if FAST else 8192
n = nperseg * (12 if FAST else 16)
sos = scipy.signal.butter(2, 100.0, "highpass", fs=fs, output="sos")
forces = scipy.signal.sosfilt(sos, np.random.default_rng(1).standard_normal((n, 8)), axis=0)
truth = ws.truth_model()
sensors = sh.simulate_records(truth, forces, fs, noise=0.01, seed=2)
np.savez("records.npz", u=forces, y=sensors)
est = sh.estimate_frf(forces, sensors, fs, nperseg=nperseg, freq_range=(150.0, 2200.0),
                      hold="zoh")
z = np.abs(est.H - truth.frf(est.freq)) ** 2 / est.variance
print(f"estimate: {est.freq.size} lines; normalised error |H - H_true|^2 / var has mean "
      f"{z.mean():.2f} and median {np.median(z):.2f} (calibrated: 1 and ln 2 = 0.69)")

fig, ax = plt.subplots(figsize=(8, 4.5))
o, i = 10, 2
ax.loglog(frf.freq, np.abs(truth.frf(frf.freq)[:, o, i]), "k", lw=1, label="truth")
ax.loglog(back.freq, np.abs(back.H[:, o, i]), lw=1, label="UFF file (accelerance)")
ax.loglog(est.freq, np.abs(est.H[:, o, i]), lw=1, alpha=0.8, label="H1 from time records")
ax.loglog(est.freq, np.sqrt(est.variance[:, o, i]), ":", lw=1, label="its standard deviation")
ax.set(xlabel="frequency [Hz]", ylabel=f"|H| y{o + 1}/u{i + 1} [m/N]",
       title="One stage, two kinds of measurement")
ax.legend(fontsize=8)
ax.grid(True, which="both", alpha=0.3)
fig.tight_layout()

# %%
# A configuration for each
# ------------------------
# ``spatial-hinf demo --write-config bench.toml`` (here
# :func:`~spatial_hinf.config.write_benchmark_config`) writes the benchmark as a
# configuration: plate, region of interest, layouts, design settings, trajectory. Only
# its ``[data]`` table changes: the UFF file, or the time records (their band and the
# variance weighting for the fit). ``[truth] model = "benchmark"`` simulates the
# closed loop on the plate; on a real stage use ``"identified"``.
text = write_benchmark_config("bench.toml").read_text()
data_uff = '[data]\nsource = "frf"\nfile = "stage.uff"\n'
data_time = (f'[data]\nsource = "time"\nfiles = ["records.npz"]\nfs = {fs!r}\n'
             f'nperseg = {nperseg}\nhold = "zoh"\nfreq_range = [150.0, 2200.0]\n')
configs = {}
for name, data in (("uff", data_uff), ("time", data_time)):
    t = re.sub(r"\[data\]\n(?:[^\[\n][^\n]*\n)*", data, text)
    if name == "time":
        t = t.replace('weights = "relative"', 'weights = "variance"')
    Path(f"{name}.toml").write_text(t.replace('dir = "study_out"', f'dir = "out_{name}"'))
    configs[name] = load_config(f"{name}.toml")

# (the quick build of the documentation runs the UFF study only)
results = {name: run_config(cfg, out=cfg.out, figures=False, progress=lambda m: None)
           for name, cfg in configs.items() if not (FAST and name == "time")}
for name, m in results.items():
    print(f"{name:>4}: peak e_z global {m['global']['peak_ez']:.3e} m, local "
          f"{m['local']['peak_ez']:.3e} m, ratio {m['ratio_peak_ez']:.3f}; gamma "
          f"{m['gamma_global']:.4f}")

# %%
# The controller, for a real-time target
# --------------------------------------
# The study saved the certified global design (``controller.npz``; any change to the
# file is refused on load) and exported it as ``.mat`` and ``.json``: the discrete
# blocks in the order they run (input map, prefilter, Q, M), ``Ts``, ``tau`` and a
# test vector. A plain loop over the exported matrices -- what the real-time code
# does -- reproduces the library's forces sample by sample.
import json  # noqa: E402

design = sh.load_design(Path(configs["uff"].out) / "controller.npz")
doc = json.loads((Path(configs["uff"].out) / "controller.json").read_text())


def arr(v):
    return np.asarray(v["data"], dtype=float).reshape(v["shape"])


r, u_ref = arr(doc["test_r"]), arr(doc["test_u"])
blocks = [{p: arr(doc[b][p]) for p in "ABCD"} for b in doc["order"]]
states = [np.zeros(b["A"].shape[0]) for b in blocks]
u = np.empty_like(u_ref)
tau, last = doc["tau"], r.shape[0] - 1
for k in range(r.shape[0]):
    # the preview: r(k + tau), and with half_sample the mean with the next sample
    v = 0.5 * (r[min(k + tau, last)] + r[min(k + tau + 1, last)]) if doc["half_sample"] \
        else r[min(k + tau, last)]
    for b, x in zip(blocks, states, strict=True):
        v, x[:] = b["C"] @ x + b["D"] @ v, b["A"] @ x + b["B"] @ v
    u[k] = v
print(f"blocks {doc['order']}; loop vs apply(): max |difference| "
      f"{np.abs(u - u_ref).max() / np.abs(u_ref).max():.1e} of the peak force")

fig, ax = plt.subplots(figsize=(6, 3.5))
names = list(results)
x = np.arange(len(names))
for k, kind in enumerate(("global", "local")):
    ax.bar(x + 0.35 * k, [results[n][kind]["peak_ez"] * 1e9 for n in names], 0.35,
           label=kind)
ax.set(xticks=x + 0.175, xticklabels=[f"from the {n} data" for n in names],
       ylabel="peak |e_z| [nm]", title="The study on both data sets")
ax.legend()
fig.tight_layout()
plt.show()
