"""Population benchmark of :func:`spatial_hinf.hinfsyn` (issue 14, criterion 3).

Runs both methods on the seeded random plants (``random_plant(seed)``, seeds 0-599 by
default, ``gamma_tol = 1e-5`` as the slow tests use them) and on the problem classes (issue
14's mixed-sensitivity families, the SLICOT SB10DD example, the wafer tracking plants), and
prints per engine and method: how many designs returned, were certified and failed (by
exception type), LMI/Riccati agreement, total and median time, and a table of the problem
classes beside python-control's gammas (``tests/data/reference_gammas.json``).

Each ``--src DIR`` is a checkout of the library measured in its own worker subprocess with
``PYTHONPATH=DIR`` (its ``spatial_hinf``; the plants always come from this repository's
``tests/``), so an old and a new engine are measured in one run on the same machine. The
tasks alternate between the engines plant by plant (and with ``--jobs 2`` two run at once),
so that machine load falls on both alike::

    nice -n 10 python benchmarks/population.py --src /work/old --src /work/main \\
        --out benchmarks/results/population_old_vs_new.json
    python benchmarks/population.py --src /work/old --no-seeds     # the classes only
    python benchmarks/population.py --from-json FILE.json          # print a saved run

Without ``--src`` the installed ``spatial_hinf`` is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import queue
import select
import statistics
import subprocess
import sys
import threading
import time
import traceback
from collections import Counter
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
REFERENCE_JSON = TESTS / "data" / "reference_gammas.json"
# one BLAS thread per process: the problems are small and the box has 2 shared cores
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
METHODS = ("lmi", "riccati")
AGREE_REL = 1e-4  # issue 14: LMI and Riccati agree within 1e-4 relative ...
AGREE_ABS = 1e-8  # ... or absolutely for gamma ~ 0 (the slow tests' rule)
MAX_PROCESSES = 2  # the machine has 2 cores, shared with other work


# ------------------------------------------------------------------------------ plants
def plant_items(seeds: range, classes: bool) -> list[dict[str, Any]]:
    """The plants to run, as JSON-able descriptions a worker can rebuild.

    Parameters
    ----------
    seeds : range
        Seeds of ``random_plant``.
    classes : bool
        Also the problem classes of ``tests/_problem_classes.py``, SB10DD and the two wafer
        tracking plants.

    Returns
    -------
    list of dict
        ``{"kind": "seed" | "class" | "sb10dd" | "wafer", "id": ...}``.
    """
    items: list[dict[str, Any]] = [{"kind": "seed", "id": s} for s in seeds]
    if classes:
        from _problem_classes import CASES

        items += [{"kind": "class", "id": c.name} for c in CASES]
        items.append({"kind": "sb10dd", "id": "SB10DD"})
        items += [{"kind": "wafer", "id": w} for w in ("lowpass", "1e6")]
    return items


def build_plant(item: dict[str, Any]) -> tuple[Any, int, int]:
    """``(P, nmeas, ncon)`` for an item of :func:`plant_items` (fixtures of this repository)."""
    import _fixtures_synthesis as fx

    kind, ident = item["kind"], item["id"]
    if kind == "seed":
        return fx.random_plant(int(ident))
    if kind == "class":
        from _problem_classes import CASES

        return next(c for c in CASES if c.name == ident).build()
    if kind == "sb10dd":
        return fx.sb10dd_example()
    if kind == "wafer":
        G, nmeas, ncon = fx.wafer_tracking_plant(ident)
        return G.sys, nmeas, ncon
    raise ValueError(f"unknown plant kind {kind!r}")


def item_key(item: dict[str, Any]) -> str:
    """Printable label of a plant, e.g. ``"seed 17"`` or ``"SB10DD"``."""
    if item["kind"] == "seed":
        return f"seed {item['id']}"
    if item["kind"] == "wafer":
        return f"wafer tracking ({item['id']})"
    return str(item["id"])


# ------------------------------------------------------------------------------ worker
def closed_loop_norm(P: Any, K: Any, nmeas: int, ncon: int) -> tuple[float, bool, Any]:
    """``(||F_l(P, K)||_inf, stable, poles)`` by the measured engine's public ``lft`` and
    ``hinf_norm``, the stability from the loop's eigenvalues (numpy), not the engine's."""
    import numpy as np

    import spatial_hinf

    cl = spatial_hinf.synthesis.lft(P, K, nmeas, ncon)
    ev = np.linalg.eigvals(np.asarray(cl.A, dtype=float)) if cl.nstates else np.zeros(0)
    stable = bool(np.all(np.abs(ev) < 1.0) if cl.dt else np.all(ev.real < 0.0))
    return float(spatial_hinf.hinf_norm(cl)), stable, ev


def _design(P: Any, nmeas: int, ncon: int, method: str,
            gamma_tol: float | None) -> dict[str, Any]:
    """One ``hinfsyn`` call, its result or its exception as a JSON-able record
    (``gamma_tol=None``: the engine's default)."""
    import spatial_hinf

    rec: dict[str, Any] = {"gamma": None, "gamma_lower": None, "status": None,
                           "certified": False, "verified_norm": None, "stable": None,
                           "exc_type": None, "exc_msg": None, "attempts": None}
    t0 = time.perf_counter()
    try:
        kw = {} if gamma_tol is None else {"gamma_tol": gamma_tol}
        r = spatial_hinf.hinfsyn(P, nmeas, ncon, method=method, **kw)
    except Exception as exc:  # noqa: BLE001 - every failure is a measurement
        rec["seconds"] = time.perf_counter() - t0
        rec["exc_type"] = type(exc).__name__
        rec["exc_msg"] = str(exc)[:400]
        if getattr(exc, "attempts", None) is not None:
            rec["attempts"] = len(exc.attempts)
        return rec
    rec["seconds"] = time.perf_counter() - t0
    rec.update(gamma=float(r.gamma), status=str(r.status),
               gamma_lower=None if r.gamma_lower is None else float(r.gamma_lower),
               certified=bool(r.certificate.ok), wall_time=float(r.wall_time))
    if getattr(r, "attempts", None) is not None:
        rec["attempts"] = len(r.attempts)
    # the engine's certificate, re-checked through the public norm and the loop's poles
    try:
        rec["verified_norm"], rec["stable"], _ = closed_loop_norm(P, r.K, nmeas, ncon)
    except Exception as exc:  # noqa: BLE001 - a missing or moved helper must not stop a run
        rec["verify_error"] = f"{type(exc).__name__}: {str(exc)[:200]}"
    return rec


def worker(tests_dir: Path) -> None:
    """Serve tasks from stdin: one JSON line in (item, method, gamma_tol), one out.

    The protocol uses a private copy of the original stdout; file descriptor 1 is pointed
    at stderr so that anything the engine prints cannot corrupt it.
    """
    import warnings

    sys.path.insert(0, str(tests_dir))
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    warnings.simplefilter("ignore")
    import _fixtures_synthesis as fx

    import spatial_hinf

    # one untimed design per method first: the imports, cvxpy's canonicalisation caches and
    # the solver's first call would otherwise be charged to whichever plant comes first
    P, nmeas, ncon = fx.random_plant(3, n=3, discrete=False, singular=False)
    for method in METHODS:
        _design(P, nmeas, ncon, method, 1e-4)
    hello = {"spatial_hinf": str(Path(spatial_hinf.__file__).resolve().parent),
             "version": getattr(spatial_hinf, "__version__", None), "pid": os.getpid()}
    proto.write(json.dumps(hello) + "\n")
    cache: tuple[str, Any] | None = None
    for line in sys.stdin:
        task = json.loads(line)
        key = json.dumps(task["item"], sort_keys=True)
        try:
            if cache is None or cache[0] != key:  # both methods of a plant build it once
                cache = (key, build_plant(task["item"]))
            P, nmeas, ncon = cache[1]
            rec = _design(P, nmeas, ncon, task["method"], task["gamma_tol"])
        except Exception as exc:  # noqa: BLE001 - e.g. a fixture using a moved private name
            cache = None
            rec = {"gamma": None, "certified": False, "seconds": 0.0,
                   "exc_type": "PlantBuildError",
                   "exc_msg": f"{type(exc).__name__}: {str(exc)[:300]}",
                   "traceback": traceback.format_exc()[-800:]}
        proto.write(json.dumps(rec) + "\n")


# ------------------------------------------------------------------------------ parent
class Engine:
    """A worker subprocess importing ``spatial_hinf`` from ``src`` (``None``: installed).

    Parameters
    ----------
    src : Path or None
        Checkout whose ``spatial_hinf`` to measure.
    log : file
        Where the worker's stderr (warnings, prints) goes.
    """

    def __init__(self, src: Path | None, log: IO[str]) -> None:
        self.src, self.log = src, log
        self.label = engine_label(src)
        self.proc: subprocess.Popen[str] | None = None
        self.info: dict[str, Any] = {}

    def start(self) -> None:
        env = dict(os.environ)
        for v in THREAD_VARS:
            env[v] = "1"
        env["PYTHONHASHSEED"] = "0"
        env["PYTHONDONTWRITEBYTECODE"] = "1"  # measure a checkout without writing into it
        if self.src is not None:
            env["PYTHONPATH"] = str(self.src)
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log, text=True,
            env=env, cwd=str(ROOT), bufsize=1)
        hello = self._read(timeout=300.0)
        if hello is None:
            raise RuntimeError(f"{self.label}: worker did not start (see the log)")
        if self.src is not None and not Path(hello["spatial_hinf"]).is_relative_to(
                self.src.resolve()):
            raise RuntimeError(f"{self.label}: imported spatial_hinf from "
                               f"{hello['spatial_hinf']}, not from {self.src}")
        self.info = hello

    def _read(self, timeout: float) -> dict[str, Any] | None:
        assert self.proc is not None and self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not ready:
            return None
        line = self.proc.stdout.readline()
        return json.loads(line) if line else None

    def run(self, task: dict[str, Any], timeout: float) -> dict[str, Any]:
        """The record of one task; a hung or crashed worker is replaced."""
        if self.proc is None or self.proc.poll() is not None:
            self.start()
        assert self.proc is not None and self.proc.stdin is not None
        t0 = time.perf_counter()
        self.proc.stdin.write(json.dumps(task) + "\n")
        self.proc.stdin.flush()
        rec = self._read(timeout)
        if rec is None:
            crashed = self.proc.poll() is not None
            self.stop()
            rec = {"gamma": None, "certified": False, "seconds": time.perf_counter() - t0,
                   "exc_type": "WorkerCrash" if crashed else "Timeout",
                   "exc_msg": f"no answer within {timeout:g} s" if not crashed else
                   "the worker died (see the log)"}
        return rec

    def stop(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
            self.proc = None


#: The packages whose versions decide an engine's numbers (the SDP and LAPACK paths).
PACKAGES = ("numpy", "scipy", "cvxpy", "clarabel", "control", "slycot")


def package_versions() -> dict[str, str | None]:
    """Installed versions of :data:`PACKAGES` (``None`` where absent): LMI answers near the
    1e-4 agreement threshold move with the solver's and the BLAS's rounding, so a result
    file names the versions it was measured with."""
    from importlib import metadata

    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def engine_label(src: Path | None) -> str:
    """``"<dir name>@<short commit>"`` of a checkout (``"installed"`` for ``None``)."""
    if src is None:
        return "installed"
    commit = git_commit(src)
    return f"{src.name}@{commit[:7]}" + ("+dirty" if commit.endswith("+dirty") else "")


def git_commit(src: Path) -> str:
    """HEAD commit of a checkout, with ``+dirty`` if it has uncommitted changes to tracked
    files (``"?"`` outside git)."""
    try:
        head = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True,
                               text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"
    return head + ("+dirty" if dirty else "")


def tasks(items: list[dict[str, Any]], engines: list[Engine], methods: Iterable[str],
          gamma_tol: float | None) -> Iterator[tuple[Engine, dict[str, Any]]]:
    """Every (engine, task), the engines alternating plant by plant.

    The engine that goes first is rotated with the plant, so that neither is always the
    one running while the machine is busier (or the plant's build cache is cold).
    """
    for i, item in enumerate(items):
        order = engines[i % len(engines):] + engines[: i % len(engines)]
        for method in methods:
            for eng in order:
                yield eng, {"item": item, "method": method, "gamma_tol": gamma_tol}


def run_all(engines_by_src: dict[str, list[Engine]], items: list[dict[str, Any]],
            methods: list[str], gamma_tol: float | None, jobs: int, timeout: float,
            save: Any) -> list[dict[str, Any]]:
    """Run the tasks on ``jobs`` threads, each driving one idle worker of the task's engine.

    ``save(records)`` is called every few records so that an interrupted run keeps its data.
    """
    first = [pool[0] for pool in engines_by_src.values()]
    todo: queue.Queue[tuple[int, str, dict[str, Any]]] = queue.Queue()
    for n, (eng, task) in enumerate(tasks(items, first, methods, gamma_tol)):
        todo.put((n, eng.label, task))
    idle: dict[str, queue.Queue[Engine]] = {}
    for label, pool in engines_by_src.items():
        idle[label] = queue.Queue()
        for e in pool:
            idle[label].put(e)
    records: list[dict[str, Any]] = []
    lock = threading.Lock()
    total = todo.qsize()

    def loop() -> None:
        while True:
            try:
                got = todo.get_nowait()
            except queue.Empty:
                return
            n, label, task = got
            eng = idle[label].get()
            try:
                rec = eng.run(task, timeout)
            finally:
                idle[label].put(eng)
            rec.update(engine=label, kind=task["item"]["kind"], id=task["item"]["id"],
                       method=task["method"], order=n)
            with lock:
                records.append(rec)
                done = len(records)
                if done % 20 == 0 or done == total:
                    save(records)
                print(f"[{done}/{total}] {label:>16s} {item_key(task['item']):>36s} "
                      f"{task['method']:>7s} {fmt(rec.get('gamma'), 10)} "
                      f"{rec.get('status') or rec.get('exc_type')} {rec['seconds']:.2f}s",
                      file=sys.stderr, flush=True)

    threads = [threading.Thread(target=loop) for _ in range(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    records.sort(key=lambda r: r["order"])
    return records


# ------------------------------------------------------------------------------ summary
def fmt(x: float | None, width: int = 12, prec: int = 7) -> str:
    """A gamma or a gap right-aligned, ``-`` when missing."""
    return f"{'-':>{width}s}" if x is None else f"{x:>{width}.{prec}g}"


def _counts(counts: dict[str, int]) -> str:
    """``{"a": 2, "b": 1}`` -> ``"a 2, b 1"`` (``"0"`` when empty)."""
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "0"


def agreement(recs: list[dict[str, Any]]) -> dict[str, Any]:
    """LMI vs Riccati on the plants where both returned a design.

    Returns
    -------
    dict
        ``both`` (count), ``agree`` (within :data:`AGREE_REL` relative or :data:`AGREE_ABS`),
        ``disagree`` (list of ``[id, gamma_lmi, gamma_riccati]``), ``worst`` relative gap.
    """
    by_id: dict[Any, dict[str, float]] = {}
    for r in recs:
        if r.get("gamma") is not None:
            by_id.setdefault(r["id"], {})[r["method"]] = r["gamma"]
    both = agree = 0
    worst = 0.0
    disagree = []
    for ident, g in by_id.items():
        if "lmi" not in g or "riccati" not in g:
            continue
        both += 1
        diff = abs(g["lmi"] - g["riccati"])
        rel = diff / max(min(g["lmi"], g["riccati"]), AGREE_ABS)
        worst = max(worst, rel)
        if rel <= AGREE_REL or diff <= AGREE_ABS:
            agree += 1
        else:
            disagree.append([ident, g["lmi"], g["riccati"]])
    return {"both": both, "agree": agree, "disagree": disagree, "worst": worst}


def method_stats(recs: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts and times of one engine's records of one method."""
    secs = [r["seconds"] for r in recs]
    returned = [r for r in recs if r.get("gamma") is not None]
    return {
        "run": len(recs),
        "returned": len(returned),
        "certified": sum(bool(r.get("certified")) for r in returned),
        # the public norm of F_l(P, K) within 1e-6 of the returned gamma, loop stable
        "verified": sum(bool(r.get("stable")) and r.get("verified_norm") is not None
                        and abs(r["verified_norm"] - r["gamma"]) <= 1e-6 * max(r["gamma"], 1)
                        for r in returned),
        "status": dict(Counter(r["status"] for r in returned)),
        "failed": dict(Counter(r["exc_type"] for r in recs if r.get("exc_type"))),
        "total_s": sum(secs),
        "median_s": statistics.median(secs) if secs else None,
    }


def summarise(records: list[dict[str, Any]], engines: list[str],
              methods: list[str]) -> dict[str, Any]:
    """Per engine: per method :func:`method_stats` over the seeds, and :func:`agreement`
    over the seeds and over the other plants."""
    out: dict[str, Any] = {}
    for eng in engines:
        mine = [r for r in records if r["engine"] == eng]
        seeds = [r for r in mine if r["kind"] == "seed"]
        others = [r for r in mine if r["kind"] != "seed"]
        out[eng] = {
            "seeds": {m: method_stats([r for r in seeds if r["method"] == m]) for m in methods},
            "classes": {m: method_stats([r for r in others if r["method"] == m])
                        for m in methods},
            "agreement_seeds": agreement(seeds),
            "agreement_classes": agreement(others),
        }
    return out


def load_reference() -> dict[str, Any]:
    """python-control's gammas by case name (``{}`` before the JSON exists)."""
    if not REFERENCE_JSON.is_file():
        return {}
    return json.loads(REFERENCE_JSON.read_text())["cases"]


def print_report(records: list[dict[str, Any]], summary: dict[str, Any],
                 engines: list[str], methods: list[str]) -> None:
    """The side-by-side tables: population counts and times, then the problem classes."""
    w = max(16, *(len(e) for e in engines)) + 2
    for part in ("seeds", "classes"):
        if not any(summary[e][part][m]["run"] for e in engines for m in methods):
            continue
        print(f"\n== {'random plants' if part == 'seeds' else 'problem classes'} ==")
        print(f"{'':30s}" + "".join(f" {e:>{w}s}" for e in engines))
        for m in methods:
            rows = [("returned", lambda s: f"{s['returned']}/{s['run']}"),
                    ("certified", lambda s: str(s["certified"])),
                    ("verified (public norm)", lambda s: str(s["verified"])),
                    ("status", lambda s: _counts(s.get("status", {}))),
                    ("failed", lambda s: _counts(s["failed"])),
                    ("total time [s]", lambda s: f"{s['total_s']:.1f}"),
                    ("median time [s]", lambda s: fmt(s["median_s"], 0, 3).strip())]
            for name, get in rows:
                cells = [get(summary[e][part][m]) for e in engines]
                print(f"{m + ' ' + name:30s}" + "".join(f" {c:>{w}s}" for c in cells))
        cells = []
        for e in engines:
            a = summary[e][f"agreement_{part}"]
            cells.append(f"{a['agree']}/{a['both']}")
        print(f"{'LMI~Riccati (1e-4 rel)':30s}" + "".join(f" {c:>{w}s}" for c in cells))
        cells = [f"{summary[e][f'agreement_{part}']['worst']:.2g}" for e in engines]
        print(f"{'worst LMI/Riccati gap':30s}" + "".join(f" {c:>{w}s}" for c in cells))
        if len(engines) > 1 and "lmi" in methods:
            base = summary[engines[0]][part]["lmi"]["total_s"]
            for e in engines[1:]:
                t = summary[e][part]["lmi"]["total_s"]
                ratio = t / base if base else float("nan")
                print(f"LMI total time {e} / {engines[0]}: {t:.1f} / {base:.1f} s = {ratio:.3f}")
        for e in engines:
            for ident, gl, gr in summary[e][f"agreement_{part}"]["disagree"]:
                print(f"  {e}: disagree {ident}: lmi {gl:.8g} riccati {gr:.8g} "
                      f"({abs(gl - gr) / min(gl, gr):.2g})")
    _print_classes(records, engines, methods)


def _print_classes(records: list[dict[str, Any]], engines: list[str],
                   methods: list[str]) -> None:
    """Per non-seed plant and engine: the gammas, python-control's, the gaps, the status."""
    others = [r for r in records if r["kind"] != "seed"]
    if not others:
        return
    from _fixtures_synthesis import SB10DD_GAMMA_OPT
    from _problem_classes import CASES

    ref = load_reference()
    g_refs = {c.name: ref[c.reference_case().name]["gamma_achieved"] for c in CASES
              if c.reference_case().name in ref}
    g_refs["SB10DD"] = SB10DD_GAMMA_OPT
    print("\n== problem classes: gamma per method, reference g_ref (python-control's "
          "(SB10AD) achieved norm; SB10DD: its gamma_opt), relative gaps to it ==")
    head = (f"{'plant':42s} {'engine':>16s} " + "".join(f"{'g_' + m:>12s}" for m in methods)
            + f"{'g_ref':>12s}" + "".join(f"{'gap_' + m:>12s}" for m in methods)
            + "  status")
    print(head)
    print("-" * len(head))
    items = {r["id"]: {"kind": r["kind"], "id": r["id"]} for r in others}
    for ident, item in items.items():
        g_ref = g_refs.get(ident)
        for e in engines:
            got = {r["method"]: r for r in others if r["id"] == ident and r["engine"] == e}
            gam = [got[m].get("gamma") if m in got else None for m in methods]
            gaps = [None if g is None or g_ref is None else (g - g_ref) / g_ref for g in gam]
            status = " / ".join((got[m].get("status") or got[m].get("exc_type") or "?")
                                if m in got else "-" for m in methods)
            label = item_key(item)
            print(f"{label[:42]:42s} {e[:16]:>16s} " + "".join(fmt(g) for g in gam)
                  + fmt(g_ref) + "".join(fmt(x, 12, 2) for x in gaps) + f"  {status}")


def _gamma_tol(text: str) -> float | None:
    """``--gamma-tol`` value: a float, or ``None`` for ``"default"``."""
    return None if text == "default" else float(text)


def parse_seeds(text: str) -> range:
    """``"a:b"`` -> ``range(a, b)``, ``"a:b:c"`` -> ``range(a, b, c)`` (``"1:600:2"``: the
    discrete plants), ``"a"`` -> ``range(a, a + 1)``; ``""`` -> no seeds."""
    if not text:
        return range(0)
    parts = [int(x) for x in text.split(":")]
    return range(parts[0], parts[0] + 1) if len(parts) == 1 else range(*parts)


def main(argv: list[str] | None = None) -> int:
    """Command line; see the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, action="append", default=None,
                    help="checkout whose spatial_hinf to measure (repeatable)")
    ap.add_argument("--seeds", default="0:600", help="seed range a:b or a:b:step (default 0:600)")
    ap.add_argument("--no-seeds", action="store_const", const="", dest="seeds",
                    help="no random plants (the problem classes only)")
    ap.add_argument("--classes", action=argparse.BooleanOptionalAction, default=True,
                    help="also the problem classes, SB10DD and the wafer plants")
    ap.add_argument("--methods", default="lmi,riccati", help="comma-separated")
    ap.add_argument("--jobs", type=int, default=1, help=f"parallel designs (<= {MAX_PROCESSES})")
    ap.add_argument("--gamma-tol", type=_gamma_tol, default=1e-5,
                    help="hinfsyn's gamma_tol (default 1e-5, as the slow tests), or 'default' "
                    "for the engine's own default")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per design")
    ap.add_argument("--out", type=Path, default=None, help="JSON file of every record")
    ap.add_argument("--from-json", type=Path, default=None, help="print a saved run")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(TESTS))
    if args.worker:
        worker(TESTS)
        return 0
    if args.from_json:
        data = json.loads(args.from_json.read_text())
        engines = [e["label"] for e in data["meta"]["engines"]]
        methods = data["meta"]["methods"]
        # from the records, not the saved summary: a run still going (or interrupted) has
        # none yet, and one saved by an older version of this script lacks newer counts
        summary = summarise(data["records"], engines, methods)
        print_report(data["records"], summary, engines, methods)
        return 0
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not set(methods) <= set(METHODS):
        ap.error(f"--methods: expected a subset of {METHODS}, found {methods}")
    if not 1 <= args.jobs <= MAX_PROCESSES:
        ap.error(f"--jobs: expected 1..{MAX_PROCESSES}, found {args.jobs}")
    srcs: list[Path | None] = [s.resolve() for s in args.src] if args.src else [None]
    items = plant_items(parse_seeds(args.seeds), args.classes)
    log_path = (args.out.with_suffix(".log") if args.out else
                Path(os.environ.get("TMPDIR", "/tmp")) / "population_workers.log")
    log_path.parent.mkdir(parents=True, exist_ok=True)
    # each engine gets jobs // engines workers (at least one), so that at most `jobs`
    # designs run at once and, with two engines and two jobs, they run side by side
    per_engine = max(1, args.jobs // len(srcs))
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    with open(log_path, "w") as log:
        pools = {}
        for s in srcs:
            pool = [Engine(s, log) for _ in range(per_engine)]
            pools[pool[0].label] = pool
        labels = list(pools)
        meta = {"started": started, "argv": sys.argv, "methods": methods,
                "gamma_tol": args.gamma_tol, "jobs": args.jobs, "seeds": args.seeds,
                "classes": args.classes, "host": platform.node(), "cpus": os.cpu_count(),
                "python": platform.python_version(), "packages": package_versions(),
                "engines": []}

        def save(records: list[dict[str, Any]], final: bool = False) -> None:
            if args.out is None:
                return
            data = {"meta": meta, "records": sorted(records, key=lambda r: r["order"])}
            if final:
                data["summary"] = summarise(data["records"], labels, methods)
            tmp = args.out.with_suffix(".tmp")
            tmp.write_text(json.dumps(data, indent=1))
            tmp.replace(args.out)

        try:
            for s, (label, pool) in zip(srcs, pools.items(), strict=True):
                pool[0].start()
                meta["engines"].append({"label": label, "src": None if s is None else str(s),
                                        "commit": None if s is None else git_commit(s),
                                        **pool[0].info})
            t0 = time.perf_counter()
            records = run_all(pools, items, methods, args.gamma_tol, args.jobs,
                              args.timeout, save)
            meta["elapsed_s"] = time.perf_counter() - t0
        finally:
            for pool in pools.values():
                for e in pool:
                    e.stop()
    summary = summarise(records, labels, methods)
    save(records, final=True)
    print("engines: " + "; ".join(f"{e['label']} = {e['spatial_hinf']}"
                                   for e in meta["engines"]))
    print("packages: " + ", ".join(f"{k} {v}" for k, v in meta["packages"].items()))
    tol = "engine default" if args.gamma_tol is None else f"{args.gamma_tol:g}"
    print(f"{len(items)} plants x {len(methods)} methods, gamma_tol {tol}, "
          f"{meta['elapsed_s']:.0f} s wall")
    print_report(records, summary, labels, methods)
    if args.out:
        print(f"\nsaved {args.out} (worker log {log_path})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
