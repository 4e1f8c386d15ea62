"""Benchmark of step I1: ``fit_modal`` versus sdypy-EMA's LSCF + LSFD on the wafer stage.

Run::

    python benchmarks/identification.py            # both damping models and sdypy-EMA
    python benchmarks/identification.py --quick    # fit_modal (modal damping) only

Data: ``WaferStage().measure_frf(noise=0.01, seed=0)`` -- 8 inputs x 34 outputs x
2400 lines (1 Hz .. 2170 Hz), truth 3 rigid + 24 flexible modes (the band holds
the first 6). Reference values: ``WaferStage().model(6)``.

sdypy-EMA (``pip install sdypy-EMA``) is a single-reference tool: all 272 channels
are stacked as "locations", LSCF poles are computed on the full band and picked
with the *true* frequencies (as its users do from a stabilisation chart), then
LSFD (with lower and upper residuals) gives one complex residue per channel and
mode; a rank-1 SVD of each mode's 34 x 8 residue gives its output and input
shapes. fit_modal gets no true values at all.

Printed: per-mode frequency error, damping error and MAC of L_hat columns and R
rows, rigid-body input rows, FRF noise ratio, iterations, wall and CPU time (median
of the repeats for both tools, measured in the same run).

Large campaign (``--large``, also part of the default run): a bigger stage of the same
truth model (``WaferStage(lx=0.92, ly=0.72, thickness=0.04)``) measured by an 8 x 8
sensor grid and 16 actuators on 10 000 lines up to 1.2 x its 6th flexible mode, with
the noise model of ``WaferStage.measure_frf``; fit_modal's wall time and the peak of
the memory it allocates (``tracemalloc``, which sees numpy's buffers), with the
frequency error and MAC against that stage's truth.
"""

from __future__ import annotations

import argparse
import os
import sys

# BLAS threads must be fixed before numpy is imported. On a shared 2-core machine a
# multi-threaded OpenBLAS spin-waits on its small GEMMs; "--threads N" (default 1)
# sets OPENBLAS_NUM_THREADS / OMP_NUM_THREADS unless they are already set.
if "--threads" in sys.argv:
    _nt = sys.argv[sys.argv.index("--threads") + 1]
else:
    _nt = "1"
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, _nt)

import time  # noqa: E402
import tracemalloc  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from spatial_hinf.identification import fit_modal  # noqa: E402
from spatial_hinf.modal import FrequencyResponse  # noqa: E402
from spatial_hinf.wafer_stage import WaferStage  # noqa: E402


def mac(a: np.ndarray, b: np.ndarray) -> float:
    return float(abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real))


def run_fit_modal(frf, truth, repeat: int = 1, **kw) -> dict:
    walls, cpus = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fit = fit_modal(frf, n_flex=6, **kw)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    wall, cpu = float(np.median(walls)), float(np.median(cpus))
    m = fit.model
    rows = []
    for i in range(3, 9):
        rows.append(dict(f=m.freq_hz[i], df=m.omega[i] / truth.omega[i] - 1,
                         dz=np.diag(m.damping_matrix)[i] / (2 * m.omega[i]) / truth.zeta[i] - 1
                         if truth.zeta is not None else np.nan,
                         macL=mac(m.L_hat[:, i], truth.L_hat[:, i]),
                         macR=mac(m.R[i], truth.R[i])))
    rigid = [np.linalg.norm(m.R[i] - truth.R[i]) / np.linalg.norm(truth.R[i]) for i in range(3)]
    return dict(rows=rows, rigid=rigid, wall=wall, cpu=cpu, noise=fit.noise_ratio,
                err=fit.error, it=fit.iterations, conv=fit.converged, fit=fit,
                walls=walls)


def run_sdypy(frf, truth, pol_order: int, repeat: int = 1) -> dict:
    try:
        from sdypy import EMA
    except ImportError as exc:
        return dict(error=f"sdypy-EMA not installed ({exc}); pip install sdypy-EMA")
    ny, nu = frf.H.shape[1:]
    data = np.asarray(frf.H).reshape(frf.freq.size, ny * nu).T       # (locations, freq)
    walls, cpus = [], []
    try:
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = EMA.Model(frf=data, freq=np.asarray(frf.freq),
                                  lower=float(frf.freq[0]), upper=float(frf.freq[-1]),
                                  pol_order_high=pol_order, frf_form="receptance")
                model.get_poles(show_progress=False)
                model.select_closest_poles(list(truth.freq_hz[3:]))
                _, A = model.get_constants(method="lsfd", whose_poles="own", upper_r=True,
                                           lower_r=True)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    except Exception as exc:  # report, do not hide
        return dict(error=f"sdypy-EMA failed: {type(exc).__name__}: {exc}")
    wall, cpu = float(np.median(walls)), float(np.median(cpus))
    fn, xi = np.asarray(model.nat_freq), np.asarray(model.nat_xi)
    A = np.asarray(A)[:, : fn.size].reshape(ny, nu, fn.size)
    rows = []
    for k in range(fn.size):
        i = 3 + k
        U, S, Vt = np.linalg.svd(A[:, :, k])
        wn = np.abs(fn[k] * 2 * np.pi)
        rows.append(dict(f=fn[k], df=wn / truth.omega[i] - 1, dz=xi[k] / truth.zeta[i] - 1,
                         macL=mac(U[:, 0], truth.L_hat[:, i]),
                         macR=mac(Vt[0].conj(), truth.R[i])))
    return dict(rows=rows, wall=wall, cpu=cpu, walls=walls)


def large_campaign(n_lines: int = 10_000, noise: float = 0.01, seed: int = 0):
    """The 64-output x 16-input campaign on a bigger stage of the same truth model."""
    ws = WaferStage(lx=0.92, ly=0.72, thickness=0.04)
    gx = np.linspace(0.03, ws.lx - 0.03, 8)
    gy = np.linspace(0.03, ws.ly - 0.03, 8)
    s_xy = np.column_stack([a.ravel() for a in np.meshgrid(gx, gy, indexing="ij")])
    rng = np.random.default_rng(1)
    a_xy = rng.uniform([0.02, 0.02], [ws.lx - 0.02, ws.ly - 0.02], (16, 2))
    f = ws.default_freq(n_lines)
    truth = ws.truth_model(s_xy, a_xy)
    H = truth.frf(f)
    # the noise model of WaferStage.measure_frf, on this layout
    sigma = noise * (np.abs(H) + 0.01 * np.median(np.abs(H), axis=0, keepdims=True))
    rng = np.random.default_rng(seed)
    H += sigma * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)) / np.sqrt(2)
    frf = FrequencyResponse(f, H, output_xy=s_xy, input_xy=a_xy, variance=sigma ** 2)
    return frf, ws.truth_model(s_xy, a_xy, 9)


def run_large(n_lines: int = 10_000) -> str:
    frf, truth = large_campaign(n_lines)
    ny, nu = frf.H.shape[1:]
    tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = fit_modal(frf, n_flex=6)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    m = fit.model
    df = np.abs(m.omega[3:] / truth.omega[3:] - 1).max()
    dz = np.abs(m.zeta[3:] / truth.zeta[3:] - 1).max()
    macs = [min(mac(m.L_hat[:, i], truth.L_hat[:, i]), mac(m.R[i], truth.R[i]))
            for i in range(3, 9)]
    warn = "; ".join(str(w.message)[:60] for w in caught) or "none"
    return (f"large campaign: {nu} inputs x {ny} outputs x {frf.freq.size} lines "
            f"({frf.freq[0]:.0f}..{frf.freq[-1]:.0f} Hz): fit_modal wall {wall:.2f} s, "
            f"CPU {cpu:.2f} s, peak memory {peak / 2 ** 30:.3f} GiB (tracemalloc, fit only); "
            f"max |df| {100 * df:.5f} %, max |dzeta| {100 * dz:.3f} %, min MAC {min(macs):.6f}, "
            f"noise ratio {fit.noise_ratio:.3f}, {fit.iterations} LM iterations, "
            f"converged {fit.converged}, warnings: {warn}")


def _fmt(v, spec):
    return format(v, spec) if np.isfinite(v) else "n/a"


def table(results: dict, truth) -> str:
    names = list(results)
    lines = []
    hdr = f"{'mode':>4} {'f true [Hz]':>11} | " + " | ".join(
        f"{n[:34]:^34}" for n in names)
    sub = f"{'':>4} {'':>11} | " + " | ".join(
        f"{'df [%]':>8} {'dzeta[%]':>8} {'MAC L':>7} {'MAC R':>7}" for _ in names)
    lines += [hdr, sub, "-" * len(sub)]
    for k in range(6):
        cells = []
        for n in names:
            r = results[n]
            if "error" in r:
                cells.append(f"{'(not run)':^34}")
                continue
            row = r["rows"][k]
            cells.append(f"{_fmt(100 * row['df'], '8.4f')} {_fmt(100 * row['dz'], '8.3f')} "
                         f"{row['macL']:7.5f} {row['macR']:7.5f}")
        lines.append(f"{k + 4:>4} {truth.freq_hz[3 + k]:11.2f} | " + " | ".join(cells))
    lines.append("-" * len(sub))
    for n in names:
        r = results[n]
        if "error" in r:
            lines.append(f"{n}: {r['error']}")
            continue
        extra = ""
        if "rigid" in r:
            extra = (f", rigid rows err [%] {', '.join(f'{100 * e:.3f}' for e in r['rigid'])}"
                     f", noise ratio {r['noise']:.3f}, rel. error {r['err']:.4f}, "
                     f"{r['it']} LM iterations, converged {r['conv']}")
        rep = ""
        if len(r.get("walls", [])) > 1:
            rep = f" (median of {len(r['walls'])}: " + ", ".join(
                f"{w:.2f}" for w in r["walls"]) + " s)"
        lines.append(f"{n}: wall {r['wall']:.2f} s{rep}, CPU {r['cpu']:.2f} s{extra}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fit_modal (modal damping) only")
    ap.add_argument("--pol-order", type=int, default=40, help="sdypy-EMA LSCF order")
    ap.add_argument("--threads", default="1", help="BLAS threads (default 1, see top)")
    ap.add_argument("--repeat", type=int, default=3, help="timing repeats (median is shown)")
    ap.add_argument("--large", action="store_true", help="the large campaign only")
    args = ap.parse_args()
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"cpus: {os.cpu_count()}, load average: {load}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    if args.large:
        print(run_large())
        return
    ws = WaferStage()
    frf = ws.measure_frf(noise=0.01, seed=0)
    truth = ws.model(6)
    print(f"data: {frf.H.shape[2]} inputs x {frf.H.shape[1]} outputs x {frf.freq.size} lines, "
          f"{frf.freq[0]:.0f}..{frf.freq[-1]:.0f} Hz")
    with warnings.catch_warnings():     # warm-up (imports, BLAS threads); not timed, and
        warnings.simplefilter("ignore")  # stopped early on purpose (no convergence)
        fit_modal(frf, n_flex=6, max_iter=2)
    results = {"fit_modal (no true values)": run_fit_modal(frf, truth, repeat=args.repeat)}
    if not args.quick:
        results[f"sdypy-EMA LSCF+LSFD, true f, p={args.pol_order}"] = run_sdypy(
            frf, truth, args.pol_order, repeat=args.repeat)
    print()
    print(table(results, truth))
    ours = results["fit_modal (no true values)"]
    rows = ours["rows"]
    crit = (f"fit_modal: max |df| {100 * max(abs(r['df']) for r in rows):.5f} % (<= 0.001), "
            f"max |dzeta| {100 * max(abs(r['dz']) for r in rows):.4f} % (<= 0.1), "
            f"min MAC {min(min(r['macL'], r['macR']) for r in rows):.7f} (>= 0.99999)")
    peer = [r for n, r in results.items() if n.startswith("sdypy") and "error" not in r]
    if peer:
        crit += (f"; median wall {ours['wall']:.2f} s vs sdypy-EMA {peer[0]['wall']:.2f} s "
                 f"(ratio {ours['wall'] / peer[0]['wall']:.2f})")
    print(crit)
    if not args.quick:
        wv = WaferStage(damping_coupling=0.3)
        frv = wv.measure_frf(noise=0.01, seed=0)
        tv = wv.model(6)
        print("\nnon-proportional damping (damping_coupling=0.3): undamped omega error [%]")
        for name, kw in (("modal", {}), ("viscous", {"damping": "viscous"})):
            r = run_fit_modal(frv, tv, **kw)
            dfs = ", ".join(f"{100 * row['df']:+.4f}" for row in r["rows"])
            print(f"  damping={name:8s}: {dfs}; noise ratio {r['noise']:.3f}; "
                  f"wall {r['wall']:.1f} s, CPU {r['cpu']:.1f} s, converged {r['conv']}")
        print()
        print(run_large())


if __name__ == "__main__":
    main()
