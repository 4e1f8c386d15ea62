"""The ``spatial-hinf`` command line.

``spatial-hinf demo --out DIR [--json] [--seed N] [--actuators 4|6|8]`` runs the library's
main job,
the wafer-stage study of paper Sec. 5; ``spatial-hinf demo --write-config FILE``
writes that study as a configuration file, and ``spatial-hinf study CONFIG.toml``
runs the study on the stage a configuration describes (:mod:`spatial_hinf.config`).

Every error is one line on stderr: exit status 2 for bad input or configuration, 1 for
a failed computation; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

__all__ = ["main"]

#: Exit status for bad input (arguments, configuration, data files), as argparse uses.
EXIT_INPUT = 2
#: Exit status for a computation that failed (solver, certificate, I/O while writing).
EXIT_FAILED = 1


def _progress(msg: str) -> None:
    print(f"[spatial-hinf] {msg}", flush=True)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage is behind ``--help``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"expected a finite non-negative number, found {text}")
    return v


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, found {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, found {v}")
    return v


def _output_dir(path: str) -> Path:
    """Create (if needed) and probe the output directory before any work is done."""
    from .errors import InputError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"--out: expected a directory, found the existing file {str(p)!r}")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=p, prefix=".write-test")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"--out: expected a writable directory, found {str(p)!r} "
                         f"({exc.strerror or exc})") from None
    return p


def _print_metrics(m: dict) -> None:
    g, lo = m["global"], m["local"]
    print(f"peak |e_z|: global {g['peak_ez']:.3e} m, local {lo['peak_ez']:.3e} m, "
          f"ratio {m['ratio_peak_ez']:.3f} (quasi-static reference {m['quasi_static_ratio']:.3f})")
    print(f"wafer RMS:  global {g['rms_wafer']:.3e} m, local {lo['rms_wafer']:.3e} m")
    print(f"local peak: global {g['peak_local']:.3e} m, local {lo['peak_local']:.3e} m")
    if "trajectory" in m:
        _print_limits(m)


def _demo(args: argparse.Namespace) -> int:
    if args.write_config is not None:
        from .config import write_benchmark_config

        path = write_benchmark_config(args.write_config, seed=args.seed, noise=args.noise)
        _progress(f"wrote the benchmark's configuration to {path}; run it with "
                  f"spatial-hinf study {path}")
        return 0
    from .simulation import run_study
    from .wafer_stage import WaferStage

    _output_dir(args.out)
    print(f"{'mode':>4}  {'kind':<8}  {'freq [Hz]':>10}  {'zeta [%]':>8}")
    for row in WaferStage().mode_table():
        print(f"{row['mode']:>4}  {row['kind']:<8}  {row['freq_hz']:>10.1f}  "
              f"{100 * row['zeta']:>8.2f}")
    compare = (4, 6, 8) if args.actuators != 4 else ()
    m = run_study(seed=args.seed, noise=args.noise, out=args.out, json_metrics=args.json,
                  progress=_progress, actuators=args.actuators, compare_actuators=compare)
    _print_metrics(m)
    _progress(f"done in {m['wall_time_s']:.1f} s; results in {args.out}")
    return 0


def _print_limits(m: dict) -> None:
    """The trajectory-aware design, the limits and the over-actuation table."""
    t = m["trajectory"]
    print(f"trajectory-aware: peak |e_z| {t['peak_ez']:.3e} m "
          f"({m['ratio_trajectory_global_peak_ez']:.3f} x global), wafer RMS "
          f"{t['rms_wafer']:.3e} m, peak force {t['peak_force']:.1f} N")
    print(f"limits (any forces): peak |e_z| {m['limit_peak_ez']:.2e} m, peak wafer RMS "
          f"{m['limit_peak_wafer_rms']:.3e} m, time-RMS wafer {m['limit_rms_wafer']:.3e} m")
    if "overactuation" in m:
        print(f"{'actuators':>9}  {'peak e_z glob':>13}  {'traj':>9}  {'limit':>9}  "
              f"{'pk wafer RMS glob':>17}  {'traj':>9}  {'limit':>9}")
        for n_a, o in m["overactuation"].items():
            print(f"{n_a:>9}  {o['global']['peak_ez']:>13.3e}  {o['trajectory']['peak_ez']:>9.3e}  "
                  f"{o['limit_peak_ez']:>9.2e}  {o['global']['peak_wafer_rms']:>17.3e}  "
                  f"{o['trajectory']['peak_wafer_rms']:>9.3e}  {o['limit_peak_wafer_rms']:>9.3e}")


def _study(args: argparse.Namespace) -> int:
    from .config import load_config, run_config

    cfg = load_config(args.config)
    out = _output_dir(args.out if args.out is not None else cfg.out)
    m = run_config(cfg, out=out, json_metrics=args.json, progress=_progress)
    _print_metrics(m)
    _progress(f"done in {m['wall_time_s']:.1f} s; results and controller in {out}")
    return 0


def _parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true",
                        help="show the traceback of an error")
    parser = _Parser(prog="spatial-hinf", description=__doc__.splitlines()[0],
                     parents=[common])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    demo = sub.add_parser("demo", help="run the wafer-stage study (paper Sec. 5)",
                          parents=[common])
    demo.add_argument("--out", default="demo_out", help="output directory (default: demo_out)")
    demo.add_argument("--json", action="store_true", help="write metrics.json")
    demo.add_argument("--seed", type=_nonneg_int, default=0, help="noise seed (default: 0)")
    demo.add_argument("--noise", type=_nonneg_float, default=0.01,
                      help="relative FRF noise level (default: 0.01)")
    demo.add_argument("--actuators", type=int, choices=(4, 6, 8), default=4,
                      help="control actuators (default: 4, the paper's); 6 or 8 adds the "
                           "4/6/8 over-actuation table and figure")
    demo.add_argument("--write-config", metavar="FILE", default=None,
                      help="write the benchmark study as a configuration file and stop")
    study = sub.add_parser("study", help="run the study on the stage a CONFIG.toml describes",
                           parents=[common])
    study.add_argument("config", help="configuration file (TOML)")
    study.add_argument("--out", default=None,
                       help="output directory (default: the config's [output] dir)")
    study.add_argument("--json", action="store_true", help="write metrics.json")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``spatial-hinf`` console script.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Process exit code: 0 on success, 2 for bad input or configuration, 1 for a
        failed computation.
    """
    from .errors import InputError, SpatialHinfError

    args = _parser().parse_args(argv)
    run = {"demo": _demo, "study": _study}[args.command]
    try:
        return run(args)
    except KeyboardInterrupt:
        print(f"spatial-hinf {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.debug:
            raise
        status = EXIT_INPUT if isinstance(exc, InputError) else EXIT_FAILED
        if isinstance(exc, InputError):
            what = "error"
        elif isinstance(exc, (SpatialHinfError, OSError)):
            what = "failed"
        else:  # a defect of the library, not of the input: say how to see the traceback
            what = f"internal error ({type(exc).__name__}; rerun with --debug for details)"
        msg = " ".join(str(exc).split())  # one line, whatever the message holds
        print(f"spatial-hinf {args.command}: {what}: {msg}", file=sys.stderr)
        return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
