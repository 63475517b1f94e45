"""python -m cosim.run [SSP] [options]: run the closed loop and write results, summary, figures.

Without SSP, builds what is missing (`python -m cosim.build`) and runs build/uvms_rac.ssp.
Exit codes: 0 done, 1 the run or its set-up failed (one line on stderr says why), 2 bad usage.
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

from .errors import CosimError
from .master import COUPLINGS, simulate
from .results import OUTPUT_FILES, summary_table, write_results, write_summary

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SSP = ROOT / "build" / "uvms_rac.ssp"


class ProgressBar:
    """A bar on stderr that appears only once a run has taken longer than a second."""

    def __init__(self, stream=sys.stderr, delay=1.0):
        self.stream, self.delay = stream, delay
        self.began = time.perf_counter()
        self.shown = False

    def __call__(self, fraction):
        elapsed = time.perf_counter() - self.began
        if elapsed < self.delay:
            return
        filled = int(40 * fraction)
        self.stream.write(f"\r[{'#' * filled}{'.' * (40 - filled)}] {100 * fraction:5.1f} %  {elapsed:.1f} s")
        self.stream.flush()
        self.shown = True

    def close(self):
        if self.shown:
            self.stream.write("\n")


def _parse_set(text):
    name, sep, value = text.partition("=")
    if not sep or "." not in name:
        raise argparse.ArgumentTypeError(f"{text!r} is not COMPONENT.VARIABLE=VALUE")
    return name.strip(), value.strip()


def parser():
    p = argparse.ArgumentParser(prog="python -m cosim.run", description=__doc__.splitlines()[0])
    p.add_argument("ssp", nargs="?", help=f"an .ssp archive, an SSD directory or an .ssd file (default {DEFAULT_SSP.relative_to(ROOT)})")
    p.add_argument("--plant", help="plant FMU replacing the system's")
    p.add_argument("--controller", help="controller FMU replacing the system's")
    p.add_argument("--stop-time", type=float, help="stop time [s] (default: the SSD's)")
    p.add_argument("--step", type=float, help="communication step [s] (default: the SSD's base step)")
    p.add_argument("--coupling", choices=COUPLINGS, default="gauss-seidel",
                   help="gauss-seidel: controller then plant; jacobi: both at once, one-sample delay")
    p.add_argument("--parameter-set", help="parameter set bound in the SSD (default: the first, 'paper')")
    p.add_argument("--set", dest="overrides", action="append", type=_parse_set, default=[],
                   metavar="COMPONENT.VARIABLE=VALUE", help="set a parameter (repeatable)")
    p.add_argument("--out", help="output directory (default results/<parameter set>)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    p.add_argument("--debug", action="store_true", help="show FMU log messages and tracebacks")
    return p


def _sources_newer_than(target):
    """True when a file the FMUs are built from changed after `target` was written."""
    built = target.stat().st_mtime
    sources = [p for d in ("uvms", "fmus", "ssp") for p in (ROOT / d).rglob("*")
               if p.suffix in (".py", ".toml", ".c", ".ssd", ".ssv")]
    return any(p.stat().st_mtime > built for p in sources)


def _build_default(quiet=False):
    """Make build/uvms_rac.ssp with the FMU build when it is missing or older than its sources.

    The build runs in its own process: it imports uvms and fmus.common, and in this process they
    would be the copies every FMU of the run shares (see cosim/units.py).
    """
    if DEFAULT_SSP.is_file() and not _sources_newer_than(DEFAULT_SSP):
        return DEFAULT_SSP
    done = subprocess.run([sys.executable, "-m", "cosim.build"], cwd=ROOT,
                          stdout=subprocess.DEVNULL if quiet else None)
    if done.returncode:
        raise CosimError(f"python -m cosim.build failed (exit code {done.returncode}), so {DEFAULT_SSP} is missing")
    if not DEFAULT_SSP.is_file():
        raise CosimError(f"python -m cosim.build ran but did not produce {DEFAULT_SSP}")
    return DEFAULT_SSP


def _clear(out_dir):
    # a failed run must not leave the files of an earlier one looking like its own
    for name in OUTPUT_FILES:
        (out_dir / name).unlink(missing_ok=True)


def run(args):
    ssp = Path(args.ssp) if args.ssp else _build_default(args.quiet)
    out_dir = Path(args.out) if args.out else ROOT / "results" / (args.parameter_set or "paper")
    out_dir.mkdir(parents=True, exist_ok=True)
    _clear(out_dir)
    progress = None

    def on_log(component, status, message):
        if args.debug or (status in ("Warning",) and not args.quiet):
            print(f"[{component}] {status}: {message}", file=sys.stderr)

    try:
        if not args.quiet:
            progress = ProgressBar()
        result = simulate(ssp, plant=args.plant, controller=args.controller, stop_time=args.stop_time,
                          step_size=args.step, coupling=args.coupling, parameter_set=args.parameter_set,
                          parameters=dict(args.overrides), progress=progress, on_log=on_log)
    except CosimError as e:
        write_summary({"status": "failed", "error": str(e)}, out_dir)
        raise
    finally:
        if progress is not None:
            progress.close()
    info = write_results(result, out_dir)
    if not args.no_plots and len(result.signals):
        from .plots import plot_motion, plot_time_history
        plot_motion(result, out_dir / "fig3a_motion.png")
        plot_time_history(result, out_dir / "fig3b_time_history.png")
    if not args.quiet:
        print(summary_table(info))
        print(f"results in {out_dir}")
    if result.error:
        raise CosimError(f"{result.error} (results up to then in {out_dir})")


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        run(args)
    except CosimError as e:
        if args.debug:
            raise
        print(f"error: {e}", file=sys.stderr)
        return 1
    except Exception as e:      # a bug or an unforeseen failure: still one line unless --debug
        if args.debug:
            raise
        print(f"error: {type(e).__name__}: {e} (run with --debug for the traceback)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
