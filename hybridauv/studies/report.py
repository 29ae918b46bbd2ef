"""What a Monte Carlo study hands back: the table, summary statistics and figures.

* ``runs.parquet`` / ``runs.csv``: every (run, controller) row, failed ones included;
* ``summary.csv``: per controller and metric, over the runs that flew the whole duration
  (status ``ok``, ``saturated`` or ``lost``): count, mean, std, min, 5/50/95 % quantiles, max, and
  the nominal (unperturbed, noise-free) run's value; ``summary.md`` the same for the main
  metrics, with the status counts;
* ``metrics.png``: distribution of the main metrics per controller (histograms, nominal
  value dashed);
* ``envelope.png`` / ``envelope.csv``: the 5-95 % band and the median of each sampled
  trajectory (depth, speed, heading) against time, per controller, with the reference.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..analysis.report import DOF_SIGNALS, metric_unit
from ..core.files import atomic_write
from .montecarlo import COMPLETED, KEY_COLUMNS, MonteCarloStudy

__all__ = ["QUANTILES", "SIGNAL_PLOT", "metric_columns", "column_unit", "status_counts", "summary_table",
           "main_metrics", "summary_markdown", "envelopes", "plot_metric_distributions", "plot_envelopes",
           "write_study_outputs"]

QUANTILES = (0.05, 0.5, 0.95)
#: Signal -> (axis label, factor to the plotted unit, reference column index, invert axis)
SIGNAL_PLOT = {
    "z": ("depth z [m]", 1.0, 2, True),
    "u": ("surge speed u [m/s]", 1.0, 0, False),
    "psi": ("heading psi [deg]", 180.0 / math.pi, 1, False),
}


def metric_columns(table) -> list[str]:
    """Numeric result columns (metrics, effort, saturation), not keys or drawn parameters."""
    from pandas.api.types import is_bool_dtype, is_numeric_dtype

    skip = set(KEY_COLUMNS) | {"health"}
    return [c for c in table.columns if c not in skip and not c.startswith("vary.")
            and is_numeric_dtype(table[c].dtype) and not is_bool_dtype(table[c].dtype)]


def column_unit(column: str) -> str:
    """Unit of a result column (``depth_iae`` -> ``m s``)."""
    if column in ("saturation_fraction", "effort_mean_square"):
        return "1"
    if column == "effort_variation":
        return "ranges"
    dof, _, metric = column.partition("_")
    if dof in DOF_SIGNALS:
        return metric_unit(metric, dof)
    return ""


def status_counts(table, labels) -> "object":
    """Runs per controller and status (rows: controllers in the study's order)."""
    import pandas as pd

    statuses = ["ok", "saturated", "lost", "diverged", "error"]
    counts = pd.crosstab(table["controller"], table["status"]) if len(table) else pd.DataFrame()
    counts = counts.reindex(index=list(labels), columns=statuses, fill_value=0).fillna(0).astype(int)
    counts["runs"] = counts.sum(axis=1)
    return counts


def summary_table(table, labels, nominal=None):
    """Per controller and metric: n, mean, std, min, p5, p50, p95, max, nominal (module doc)."""
    import pandas as pd

    done = table[table["status"].isin(COMPLETED)]
    rows = []
    for lab in labels:
        sub = done[done["controller"] == lab]
        nom = None
        if nominal is not None and len(nominal):
            match = nominal[nominal["controller"] == lab]
            nom = match.iloc[0] if len(match) else None
        for col in metric_columns(table):
            x = sub[col].to_numpy(dtype=float) if col in sub else np.zeros(0)
            x = x[np.isfinite(x)]
            q = np.quantile(x, QUANTILES) if x.size else [math.nan] * 3
            nv = float(nom[col]) if nom is not None and col in nom.index and nom[col] is not None else math.nan
            rows.append({"controller": lab, "metric": col, "unit": column_unit(col), "n": int(x.size),
                         "mean": float(x.mean()) if x.size else math.nan,
                         "std": float(x.std(ddof=1)) if x.size > 1 else math.nan,
                         "min": float(x.min()) if x.size else math.nan, "p5": float(q[0]), "p50": float(q[1]),
                         "p95": float(q[2]), "max": float(x.max()) if x.size else math.nan, "nominal": nv})
    return pd.DataFrame(rows)


def main_metrics(study: MonteCarloStudy, table) -> list[str]:
    """The metrics shown in the figure and the markdown summary."""
    cols = set(metric_columns(table))
    out = [f"{d}_iae" for d in DOF_SIGNALS]
    out += [f"{d}_max_abs_error" for d in dict.fromkeys(study.scenario.scenario.panels)]
    out += ["effort_variation", "saturation_fraction"]
    return [c for c in out if c in cols]


def summary_markdown(study: MonteCarloStudy, table, summary, counts) -> str:
    """The study's ``summary.md``: its settings, the status counts and the per-controller summary."""
    lines = [f"# Monte Carlo study: {study.scenario.name}", "",
             f"{table['run'].nunique() if len(table) else 0} runs x {len(study.labels)} controllers, "
             f"seed {study.seed}, duration {study.duration:g} s.", "",
             "Perturbations: " + (", ".join(f"`{d}`" for d in study.perturbations.describe()) or "none")
             + " (relative numbers in %).", ""]
    forces = study.perturbations.in_newtons(study.vehicle, study.scenario)
    if forces:
        lines += ["In newtons: " + "; ".join(forces) + ".", ""]
    lines += ["## Runs by status", "", "| controller | " + " | ".join(counts.columns) + " |",
              "|---|" + "---|" * len(counts.columns)]
    for lab, row in counts.iterrows():
        lines.append(f"| {lab} | " + " | ".join(str(int(v)) for v in row) + " |")
    from .montecarlo import health_counts, unhealthy_runs

    bad = unhealthy_runs(table)
    if bad:
        lines[0] += f" with {bad} unhealthy run{'s' if bad != 1 else ''}"
    lines += ["", "## Health (docs/health.md): completed runs failing each check", ""]
    counts_by_check = health_counts(table, study.labels)
    if not any(counts_by_check.values()):
        lines.append("Every completed run passed the health checks.")
    for lab, checks in counts_by_check.items():
        for check, n in sorted(checks.items(), key=lambda kv: -kv[1]):
            lines.append(f"- {lab}: {check} in {n} runs")
    lines += ["", "## Metrics (completed runs): median [5 %, 95 %] (nominal)", "",
              "| metric | unit | " + " | ".join(study.labels) + " |", "|---|---|" + "---|" * len(study.labels)]
    for col in main_metrics(study, table):
        cells = []
        for lab in study.labels:
            r = summary[(summary["controller"] == lab) & (summary["metric"] == col)]
            if not len(r) or r.iloc[0]["n"] == 0:
                cells.append("-")
                continue
            r = r.iloc[0]
            cells.append(f"{r['p50']:.4g} [{r['p5']:.4g}, {r['p95']:.4g}] ({r['nominal']:.4g})")
        lines.append(f"| {col} | {column_unit(col)} | " + " | ".join(cells) + " |")
    failed = table[~table["status"].isin(COMPLETED)] if len(table) else table
    if len(failed):
        lines += ["", "## Failed runs (seed to replay each)", "", "| run | run_seed | controller | status | message |",
                  "|---|---|---|---|---|"]
        for _, r in failed.head(50).iterrows():
            lines.append(f"| {r['run']} | {r['run_seed']} | {r['controller']} | {r['status']} | {r['message']} |")
        if len(failed) > 50:
            lines.append(f"| ... | | | | {len(failed) - 50} more in runs.csv |")
    return "\n".join(lines) + "\n"


def envelopes(study: MonteCarloStudy, table, trajectories, nominal_traj=None):
    """Long table t, controller, signal, p5, p50, p95, nominal over completed runs."""
    import pandas as pd

    t = study.trajectory_times
    done = table["status"].isin(COMPLETED).to_numpy() if len(table) else np.zeros(0, dtype=bool)
    frames = []
    for s in study.trajectory_signals:
        arr = trajectories[s]
        for i, lab in enumerate(study.labels):
            sel = done & (table["controller"] == lab).to_numpy()
            sub = arr[sel]
            if sub.shape[0]:
                q = np.nanquantile(sub, QUANTILES, axis=0)
            else:
                q = np.full((3, t.shape[0]), np.nan)
            nom = nominal_traj[s][i] if nominal_traj is not None else np.full(t.shape, np.nan)
            frames.append(pd.DataFrame({"t": t, "controller": lab, "signal": s, "runs": int(sub.shape[0]),
                                        "p5": q[0], "p50": q[1], "p95": q[2], "nominal": nom}))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _colors(n):
    from matplotlib import rcParams

    cycle = rcParams["axes.prop_cycle"].by_key()["color"]
    return [cycle[i % len(cycle)] for i in range(n)]


def _bins(values: np.ndarray):
    """20 bins over the values; log-spaced when positive values span more than 20x."""
    if not values.size or np.ptp(values) == 0:
        return 10, False
    lo, hi = float(values.min()), float(values.max())
    if lo > 0 and hi / lo > 20:
        return np.geomspace(lo, hi, 21), True
    return np.histogram_bin_edges(values, bins=20), False


def plot_metric_distributions(study: MonteCarloStudy, table, nominal, path, formats=("png",)):
    """Histograms of the main metrics per controller; the nominal run dashed."""
    from ..analysis.figures import save_figure
    from matplotlib.figure import Figure

    cols = main_metrics(study, table)
    n = max(1, len(cols))
    ncol = min(4, n)
    nrow = math.ceil(n / ncol)
    fig = Figure(figsize=(3.6 * ncol, 3.0 * nrow))
    axes = fig.subplots(nrow, ncol, squeeze=False)
    done = table[table["status"].isin(COMPLETED)]
    colors = _colors(len(study.labels))
    for k, col in enumerate(cols):
        ax = axes[k // ncol][k % ncol]
        values = done[col].to_numpy(dtype=float)
        values = values[np.isfinite(values)]
        bins, log_x = _bins(values)
        if log_x:
            ax.set_xscale("log")
        for lab, c in zip(study.labels, colors):
            x = done.loc[done["controller"] == lab, col].to_numpy(dtype=float)
            x = x[np.isfinite(x)]
            if x.size:
                ax.hist(x, bins=bins, histtype="step", color=c, label=f"{lab} ({x.size})", linewidth=1.4)
            if nominal is not None and len(nominal):
                v = nominal.loc[nominal["controller"] == lab, col] if col in nominal else []
                if len(v) and np.isfinite(float(v.iloc[0])):
                    ax.axvline(float(v.iloc[0]), color=c, linestyle="--", linewidth=1.0)
        ax.set_xlabel(f"{col} [{column_unit(col)}]")
        ax.set_ylabel("runs")
        ax.grid(alpha=0.3)
        if k == 0:
            ax.legend(fontsize=8)
    for k in range(len(cols), nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    failed = int((~table["status"].isin(COMPLETED)).sum()) if len(table) else 0
    fig.suptitle(f"{study.scenario.name}: metric distributions over {table['run'].nunique() if len(table) else 0} "
                 f"runs (completed runs; {failed} failed rows excluded; dashed: nominal)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, formats)


def plot_envelopes(study: MonteCarloStudy, env, path, formats=("png",)):
    """5-95 % band and median of each sampled trajectory per controller, with the reference."""
    from ..analysis.figures import save_figure
    from matplotlib.figure import Figure

    signals = list(study.trajectory_signals)
    fig = Figure(figsize=(9, 3.2 * len(signals)))
    axes = fig.subplots(len(signals), 1, squeeze=False, sharex=True)
    colors = _colors(len(study.labels))
    t = study.trajectory_times
    refs = study.scenario.reference_table(t)
    for k, s in enumerate(signals):
        ax = axes[k][0]
        label, factor, ref_col, invert = SIGNAL_PLOT.get(s, (s, 1.0, None, False))
        if ref_col is not None:
            ref = np.unwrap(refs[:, ref_col]) if s == "psi" else refs[:, ref_col]
            ax.plot(t, ref * factor, color="k", linestyle=":", linewidth=1.2, label="reference")
        for lab, c in zip(study.labels, colors):
            e = env[(env["signal"] == s) & (env["controller"] == lab)]
            if not len(e):
                continue
            n = int(e["runs"].iloc[0])
            ax.fill_between(e["t"], e["p5"] * factor, e["p95"] * factor, color=c, alpha=0.25, linewidth=0)
            ax.plot(e["t"], e["p50"] * factor, color=c, linewidth=1.4, label=f"{lab}: median, 5-95 % ({n} runs)")
            ax.plot(e["t"], e["nominal"] * factor, color=c, linewidth=0.8, linestyle="--")
        ax.set_ylabel(label)
        if invert:
            ax.invert_yaxis()
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1][0].set_xlabel("t [s]")
    fig.suptitle(f"{study.scenario.name}: envelope of the runs (dashed: nominal run)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, formats)


def write_study_outputs(study: MonteCarloStudy, folder, table, trajectories, nominal=None, nominal_traj=None,
                        formats=("png",)) -> list[Path]:
    """Every output file of the module doc, written atomically into ``folder``."""
    folder = Path(folder)
    written = [atomic_write(folder / "runs.parquet", lambda tmp: table.to_parquet(tmp, index=False)),
               atomic_write(folder / "runs.csv", lambda tmp: table.to_csv(tmp, index=False))]
    counts = status_counts(table, study.labels)
    summary = summary_table(table, study.labels, nominal)
    written.append(atomic_write(folder / "summary.csv", lambda tmp: summary.to_csv(tmp, index=False)))
    text = summary_markdown(study, table, summary, counts)
    written.append(atomic_write(folder / "summary.md", lambda tmp: Path(tmp).write_text(text)))
    env = envelopes(study, table, trajectories, nominal_traj)
    written.append(atomic_write(folder / "envelope.csv", lambda tmp: env.to_csv(tmp, index=False)))
    if len(table):
        written += plot_metric_distributions(study, table, nominal, folder / "metrics.png", formats)
        written += plot_envelopes(study, env, folder / "envelope.png", formats)
    return written
