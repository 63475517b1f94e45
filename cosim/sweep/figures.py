"""The figures of a sweep: every metric against every varied parameter, and for grid designs
with two or more varied parameters a heat map of each error metric over the first two (one
panel per coupling and value of the others), diverged and failed cases marked."""

import itertools
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

MARKERS = {"gauss-seidel": "o", "jacobi": "s"}
STATUS_STYLE = {"diverged": dict(marker="x", color="tab:red"), "failed": dict(marker="+", color="black")}
MAX_PANELS = 12


def number(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _label(study, name):
    if name in study.metric_units:
        unit = study.metric_units[name]
    else:
        unit = next(p.unit for p in study.parameters if p.name == name)
    return f"{name} [{unit}]" if unit and unit != "1" else name


def _log_axis(values):
    positive = [v for v in values if v > 0 and math.isfinite(v)]
    return len(positive) == len([v for v in values if math.isfinite(v)]) and positive \
        and max(positive) / min(positive) > 30


def metric_figure(study, rows, path):
    """Rows of panels: one per metric, one column per varied parameter. Marker per coupling;
    in grid designs one colour per combination of the other parameters' values, and on log-log
    panels a power law fitted to each such series, its exponent in the legend."""
    metrics = study.kept_metrics
    params = study.parameters
    fig, axes = plt.subplots(len(metrics), len(params), figsize=(4.4 * len(params) + 0.6, 2.6 * len(metrics) + 0.8),
                             squeeze=False, sharex="col")
    for (i, metric), (j, p) in itertools.product(enumerate(metrics), enumerate(params)):
        ax = axes[i][j]
        groups = _series(study, rows, p)
        combos = list(dict.fromkeys(key[1:] for key, _, _ in groups))
        by_combo = 1 < len(combos) <= 6
        for k, (key, label, series) in enumerate(groups):
            colour = f"C{combos.index(key[1:]) if by_combo else study.couplings.index(key[0])}"
            ok = [r for r in series if r["status"] == "completed"]
            x, y = [number(r[p.name]) for r in ok], [number(r[metric]) for r in ok]
            fit = _power_law(x, y) if p.log and study.design == "grid" else None
            if fit is not None:
                xs = np.array(sorted(x))
                ax.plot(xs, fit[1] * xs ** fit[0], "-", color=colour, lw=0.8, alpha=0.7)
                label += f": ∝ {p.name}^{fit[0]:.2f}"
            coupling = series[0]["coupling"]
            ax.plot(x, y, MARKERS.get(coupling, "^"), color=colour, ms=4, alpha=0.8, label=label,
                    mfc="none" if coupling == "jacobi" else colour)
            for status, style in STATUS_STYLE.items():
                bad = [r for r in series if r["status"] == status and math.isfinite(number(r[metric]))]
                ax.plot([number(r[p.name]) for r in bad], [number(r[metric]) for r in bad], ls="none", ms=6,
                        label=f"{status}" if bad and k == 0 else None, **style)
        if metric in study.limits:
            ax.axhline(study.limits[metric], ls="--", color="tab:red", lw=1,
                       label=f"limit {study.limits[metric]:g}" if j == 0 else None)
        if p.log:
            ax.set_xscale("log")
            ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(NullFormatter())
        if _log_axis([number(r[metric]) for r in rows]):
            ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        if j == 0:
            ax.set_ylabel(_label(study, metric), fontsize=8)
        if i == len(metrics) - 1:
            ax.set_xlabel(_label(study, p.name))
        if (p.log and study.design == "grid") or (i, j) == (0, 0):
            ax.legend(fontsize=6, loc="best")
    fig.suptitle(f"{study.name}: {len(rows)} cases" + (f" — {study.description}" if study.description else ""),
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _series(study, rows, p):
    """[(key, label, rows)]: per coupling, and in a grid per combination of the other
    parameters' values; key = (coupling, *values)."""
    others = [q.name for q in study.parameters if q is not p] if study.design == "grid" else []
    groups = {}
    for r in rows:
        groups.setdefault((r["coupling"],) + tuple(number(r[q]) for q in others), []).append(r)
    return [(key, ", ".join([key[0]] + [f"{q} = {v:g}" for q, v in zip(others, key[1:])]), members)
            for key, members in sorted(groups.items())]


def _power_law(x, y):
    """(exponent, factor) of a least-squares fit in log-log, or None with fewer than 3 points."""
    x, y = np.asarray(x), np.asarray(y)
    good = (x > 0) & (y > 0) & np.isfinite(y)
    if good.sum() < 3:
        return None
    slope, intercept = np.polyfit(np.log(x[good]), np.log(y[good]), 1)
    return float(slope), float(np.exp(intercept))


def heatmap_figures(study, rows, out_dir, boundary=None):
    """One figure per max-error metric: panels of the first two parameters' grid. Returns
    the paths written. `boundary(panel values) -> x values` draws a predicted boundary."""
    if study.design != "grid" or len(study.parameters) < 2:
        return []
    x, y, *rest = study.parameters
    panels = [dict(zip([q.name for q in rest], combo)) for combo in itertools.product(*(q.values for q in rest))]
    panels = [dict(panel, coupling=c) for panel in panels for c in study.couplings]
    if len(panels) > MAX_PANELS:
        return []
    columns = len(study.couplings)
    n_rows = len(panels) // columns
    paths = []
    errors = [m for m in study.kept_metrics if m.endswith(".max")]
    for metric in errors:
        fig, axes = plt.subplots(n_rows, columns, figsize=(4.6 * columns + 1.2, 3.3 * n_rows + 0.6), squeeze=False,
                                 layout="constrained")
        values = [number(r[metric]) for r in rows]
        finite = [v for v in values if v > 0 and math.isfinite(v)]
        norm = LogNorm(min(finite), max(finite)) if finite else None
        image = None
        for k, panel in enumerate(panels):
            ax = axes[k // columns][k % columns]
            image = _panel(ax, study, rows, metric, x, y, panel, norm)
            if boundary is not None:
                boundary(ax, panel, x, y)
            title = ", ".join(f"{n} = {v:g}" if isinstance(v, float) else f"{v}" for n, v in panel.items())
            ax.set_title(title, fontsize=8)
            ax.set_xlabel(_label(study, x.name), fontsize=8)
            ax.set_ylabel(_label(study, y.name), fontsize=8)
        if image is not None:
            fig.colorbar(image, ax=axes, label=_label(study, metric), shrink=0.6)
        fig.suptitle(f"{study.name}: {metric} (× diverged, F failed)", fontsize=9)
        path = out_dir / f"heatmap_{metric}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    return paths


def _panel(ax, study, rows, metric, x, y, panel, norm):
    def matches(r):
        return all((r[n] == v) if n == "coupling" else math.isclose(number(r[n]), v) for n, v in panel.items())
    grid = np.full((len(y.values), len(x.values)), np.nan)
    marks = []
    for r in filter(matches, rows):
        i = int(np.argmin([abs(v - number(r[y.name])) for v in y.values]))
        j = int(np.argmin([abs(v - number(r[x.name])) for v in x.values]))
        grid[i, j] = number(r[metric])
        if r["status"] in ("diverged", "failed"):
            marks.append((j, i, r["status"]))
    image = ax.imshow(grid, origin="lower", aspect="auto", norm=norm, cmap="viridis",
                      extent=(-0.5, len(x.values) - 0.5, -0.5, len(y.values) - 0.5))
    for j, i, status in marks:
        ax.text(j, i, "×" if status == "diverged" else "F", ha="center", va="center",
                color="tab:red" if status == "diverged" else "white", fontsize=11, fontweight="bold")
    ax.set_xticks(range(len(x.values)), [f"{v:g}" for v in x.values], fontsize=7, rotation=45)
    ax.set_yticks(range(len(y.values)), [f"{v:g}" for v in y.values], fontsize=7)
    return image


def _gain(study, kind, panel, y_value, y):
    """λ or γ of a panel row: varied (axis or panel), else fixed in the study, else the
    controller's default."""
    prefix = f"controller.{kind}["
    for p in study.parameters:
        if p.targets and all(t.startswith(prefix) for t in p.targets):
            coefficient = next(iter(p.targets.values()))
            return coefficient * (y_value if p is y else panel[p.name])
    fixed = [v for k, v in study.overrides.items() if k.startswith(prefix)]
    return float(fixed[0]) if fixed else {"lambda": 0.4, "gamma": 0.2}[kind]


def stability_overlay(study):
    """The bound of docs/control.md on heat maps whose x axis is the plant's added-mass scale:
    left of the line the linear model of the loop predicts divergence."""
    from .bound import critical_added_mass

    def draw(ax, panel, x, y):
        xs, ys = [], []
        for i, y_value in enumerate(y.values):
            lam, gam = _gain(study, "lambda", panel, y_value, y), _gain(study, "gamma", panel, y_value, y)
            scale = critical_added_mass(lam, gam, panel["coupling"] == "jacobi", x.values)
            if scale is not None:
                xs += [float(np.interp(scale, x.values, range(len(x.values))))] * 2
                ys += [i - 0.5, i + 0.5]
        if xs:
            ax.plot(xs, ys, "-", color="white", lw=2.2)
            ax.plot(xs, ys, "--", color="tab:red", lw=1.4, label="predicted bound (unstable to its left)")
            ax.legend(fontsize=6, loc="upper right")
    return draw
