"""What a run leaves behind: results.csv, summary.json and the tracking-error statistics."""

import json
import re

import numpy as np
from fmpy.util import write_csv

TASK_GROUPS = ("base.position", "base.rpy", "arm_R.tip", "arm_L.tip")
OUTPUT_FILES = ("results.csv", "summary.json", "fig3a_motion.png", "fig3b_time_history.png")


def group_columns(names, prefix):
    """The columns `prefix` + group, e.g. error.arm_R.tip.position[1] for group arm_R.tip."""
    return [n for n in names if re.match(re.escape(prefix) + r"[.\[]", n)]


def tracking_errors(result):
    """{group: {"unit", "rms", "max", "signals"}} from the controller's `error.*` outputs.

    Per sample the error of a group is the Euclidean norm of its components; RMS and max are
    taken over rows 1… (row 0 precedes the controller's first sample). A group whose
    components have different units is split by vector (e.g. arm_R.tip.position, …rpy)."""
    names = result.signals.dtype.names
    rows = result.signals[1:]
    stats = {}
    for group in TASK_GROUPS:
        columns = group_columns(names, "error." + group)
        by_unit = {}
        for c in columns:
            by_unit.setdefault(result.units.get(c, ""), []).append(c)
        for unit, signals in by_unit.items():
            key = group if len(by_unit) == 1 else signals[0].split("[")[0][len("error."):]
            norm = np.sqrt(sum(rows[c] ** 2 for c in signals)) if len(rows) else np.zeros(0)
            stats[key] = {"unit": unit, "signals": signals,
                          "rms": float(np.sqrt(np.mean(norm ** 2))) if norm.size else None,
                          "max": float(np.max(norm)) if norm.size else None}
    return stats


def summary(result):
    wall = result.wall_time
    return {
        "status": "failed" if result.error else "completed",
        "error": result.error,
        "coupling": result.coupling,
        "step_size": result.step_size,
        "sampling_period_T": result.sampling_period,
        "parameter_set": result.parameter_set,
        "start_time": result.start_time,
        "stop_time": result.stop_time,
        "simulated_time": result.simulated_time,
        "wall_time": wall,
        "real_time_factor": result.simulated_time / wall if wall > 0 else None,
        "tracking_error": tracking_errors(result),
        "fmus": result.components,
    }


def write_signals_csv(path, signals):
    """The CSV FMPy's write_csv writes (quoted header, each value as its shortest round-trip
    text), for a table of float64 columns, in half its time (FMPy inspects every value; what is
    left is Python's float-to-text conversion, ~0.5 µs a value)."""
    names = signals.dtype.names
    if any(signals.dtype[n] != np.float64 for n in names):
        return write_csv(path, signals)
    table = np.ascontiguousarray(signals).view((np.float64, len(names))).reshape(len(signals), len(names))
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        f.writelines(",".join(map(repr, row)) + "\n" for row in table.tolist())


def write_results(result, out_dir):
    """results.csv and summary.json in `out_dir`; returns the summary."""
    write_signals_csv(out_dir / "results.csv", result.signals)
    info = summary(result)
    write_summary(info, out_dir)
    return info


def write_summary(info, out_dir):
    with open(out_dir / "summary.json", "w") as f:
        json.dump(info, f, indent=2)
        f.write("\n")


def summary_table(info):
    """The short table the CLI prints."""
    lines = [f"{'task group':<22}{'RMS error':>14}{'max error':>14}  unit"]
    for group, s in info["tracking_error"].items():
        if s["rms"] is None:
            continue
        lines.append(f"{group:<22}{s['rms']:>14.4g}{s['max']:>14.4g}  {s['unit']}")
    rtf = info["real_time_factor"]
    lines.append(f"{info['status']}: {info['simulated_time']:.4g} s simulated in {info['wall_time']:.3g} s "
                 f"(real-time factor {rtf:.3g}), {info['coupling']}, step {info['step_size']:g} s, "
                 f"T = {info['sampling_period_T']:g} s" if rtf is not None else info["status"])
    return "\n".join(lines)
