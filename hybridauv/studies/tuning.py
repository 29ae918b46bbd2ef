"""Gain tuning: search a controller's gains that minimise a stated cost, with Optuna.

The cost of one run (one scenario, one draw of the plant) is

    J_run = sum_dof  mean|e_dof| / scale_dof  +  effort_weight * E

where ``mean|e_dof|`` is the IAE of the speed, heading and depth errors divided by the
length of the metrics window (m/s, rad, m; after the scenario's ``metrics_start``),
``scale_dof`` the error that counts as 1 (defaults: 0.1 m/s, 0.05 rad, 0.5 m) and
``E`` the actuator effort: the total travel of every actuator command, in actuator
ranges, per 100 s (the ``effort_variation`` of :mod:`hybridauv.studies.montecarlo`
scaled by 100 s / duration). A run that diverges or fails costs ``diverged_cost``.
The cost of a set of gains is the mean of J_run over the tuning scenarios and, when
``draws`` > 1 or perturbations are given, over that many Monte Carlo draws per scenario
(the same draws for every trial: common random numbers, so trials differ only by their
gains).

The search is Optuna's TPE sampler (multivariate, constant liar for batched trials),
seeded, over log-uniform ranges around the starting gains (``start / range`` to
``start * range``) or explicit ``NAME=LOW:HIGH`` ranges. Trial 0 is the starting gains,
so the result is never worse than the start on the tuning cost. Trials are asked in
batches of ``batch`` (evaluated in parallel, one Dask task each) and told in trial
order, so the same seed gives the same trials whatever the number of workers.

CMA-ES (Optuna's ``CmaEsSampler``) needs the ``cmaes`` package, which is not installed;
TPE is used.
"""

from __future__ import annotations

import json
import math
import re
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..analysis.report import DOF_SIGNALS
from ..control.config import ControllerBase
from ..control.laws import controller_from_mapping, law_module
from ..core.state import CONTROLLED_DOFS
from ..core.config import FrozenModel, toml_document
from ..core.errors import ConfigError
from ..core.files import atomic_write
from ..core.interrupts import deliver_deferred
from .montecarlo import COMPLETED, MonteCarloStudy, make_study, run_seeds, simulate_runs

__all__ = ["DOF_SECTIONS", "TuneCost", "run_cost", "GainRange", "parse_gains", "with_gains",
           "controller_to_toml", "TuneTask", "TrialResult", "evaluate", "TuneSetup", "make_tuning",
           "TuneResult", "run_tuning", "trials_table", "plot_cost_history", "compare_runs",
           "plot_comparison", "comparison_markdown", "write_tuning_outputs"]

DOF_SECTIONS = tuple(CONTROLLED_DOFS)


class TuneCost(FrozenModel):
    """The stated cost (module doc)."""

    speed_scale: float = 0.1  # m/s
    heading_scale: float = 0.05  # rad
    depth_scale: float = 0.5  # m
    effort_weight: float = 1.0  # per (actuator ranges per 100 s)
    diverged_cost: float = 1000.0

    def scale(self, dof: str) -> float:
        return float(getattr(self, f"{dof}_scale"))


def run_cost(row: dict, cost: TuneCost, duration: float, window: float) -> dict[str, float]:
    """The cost terms of one run's row (module doc): ``cost``, ``tracking``, ``effort``, per DOF."""
    if row.get("status") not in COMPLETED:
        return {"cost": cost.diverged_cost, "tracking": math.nan, "effort": math.nan,
                **{f"{d}_term": math.nan for d in DOF_SIGNALS}}
    out = {}
    tracking = 0.0
    for dof in DOF_SIGNALS:
        term = float(row[f"{dof}_iae"]) / window / cost.scale(dof)
        out[f"{dof}_term"] = term
        tracking += term
    effort = float(row["effort_variation"]) * 100.0 / duration
    total = tracking + cost.effort_weight * effort
    if not math.isfinite(total):
        total = cost.diverged_cost
    out.update(cost=total, tracking=tracking, effort=effort)
    return out


@dataclass(frozen=True)
class GainRange:
    """One searched gain: ``section.key``, its start value and search range."""

    name: str
    start: float
    low: float
    high: float
    log: bool


def _get_gain(cfg: ControllerBase, name: str) -> float:
    section, _, key = name.partition(".")
    return float(getattr(getattr(cfg, section), key))


def parse_gains(text: str | None, cfg: ControllerBase, factor: float) -> tuple[GainRange, ...]:
    """``--gains`` (comma-separated ``section.key`` or ``section.key=LOW:HIGH``) into ranges.

    Default: the law's ``TUNED`` gains (:mod:`hybridauv.control.laws`) whose start value is > 0. A gain without
    a range searches ``[start / factor, start * factor]`` log-uniformly (start > 0 needed).
    """
    if factor <= 1.0:
        raise ConfigError(f"--range {factor}: must be > 1 (the search spans start / range .. start * range)")
    if text:
        items = [t.strip() for t in text.split(",") if t.strip()]
    else:
        items = [g for g in law_module(cfg).TUNED if _get_gain(cfg, g) > 0]
    out, seen = [], set()
    for item in items:
        m = re.match(r"^([a-z]+)\.([a-z_0-9]+)(?:=([^:]+):(.+))?$", item)
        if not m:
            raise ConfigError(f"--gains '{item}': expected SECTION.KEY or SECTION.KEY=LOW:HIGH (e.g. heave.k1 "
                              f"or heave.g_hat=0:60)")
        section, key = m.group(1), m.group(2)
        name = f"{section}.{key}"
        if section not in DOF_SECTIONS:
            raise ConfigError(f"--gains '{item}': section '{section}' is not one of {list(DOF_SECTIONS)}")
        dof = getattr(cfg, section)
        gain_keys = law_module(cfg).GAIN_KEYS
        if key not in type(dof).model_fields or key not in gain_keys:
            keys = sorted(k for k in type(dof).model_fields if k in gain_keys)
            raise ConfigError(f"--gains '{item}': '{key}' is not a gain of a {cfg.kind} {section} section "
                              f"(gains: {keys})")
        if name in seen:
            raise ConfigError(f"--gains: '{name}' given twice")
        seen.add(name)
        start = _get_gain(cfg, name)
        if m.group(3) is not None:
            try:
                low, high = float(m.group(3)), float(m.group(4))
            except ValueError:
                raise ConfigError(f"--gains '{item}': LOW and HIGH must be numbers") from None
            if not high > low:
                raise ConfigError(f"--gains '{item}': HIGH ({high}) must exceed LOW ({low})")
            log = low > 0 and high / low > 10
        else:
            if start <= 0:
                raise ConfigError(f"--gains '{item}': the start value is {start:g}, so the default range "
                                  f"start/{factor:g}..start*{factor:g} is empty; give {name}=LOW:HIGH")
            low, high, log = start / factor, start * factor, True
        if not (low <= start <= high):
            start = min(max(start, low), high)
        out.append(GainRange(name, start, low, high, log))
    if not out:
        raise ConfigError(f"--gains: nothing to tune for this {cfg.kind} controller")
    return tuple(out)


def with_gains(cfg: ControllerBase, gains: dict[str, float], description: str | None = None) -> ControllerBase:
    """A copy of ``cfg`` with ``gains`` (``section.key`` -> value), validated."""
    data = cfg.model_dump()
    for name, value in gains.items():
        section, _, key = name.partition(".")
        data[section][key] = float(value)
    if description is not None:
        data["controller"]["description"] = description
    return controller_from_mapping(data, cfg.source)


# --------------------------------------------------------------------------- TOML
def controller_to_toml(cfg: ControllerBase, header: list[str] = ()) -> str:
    """A controller file (TOML) that :func:`~hybridauv.control.config.load_controller` reads back
    to an equal configuration."""
    return toml_document(cfg.model_dump(), header)


# --------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class TuneTask:
    """What a worker needs to evaluate a set of gains (sent once)."""

    base: ControllerBase
    gains: tuple[GainRange, ...]
    studies: tuple[MonteCarloStudy, ...]  # one per scenario, single controller (the base)
    draws: tuple[tuple[int, int], ...]  # (run, run_seed) of every draw
    cost: TuneCost


@dataclass(frozen=True)
class TrialResult:
    trial: int
    gains: dict
    cost: float
    terms: dict  # mean of each cost term over the evaluations
    evaluations: list  # one dict per (scenario, draw)
    failed: int


def evaluate(task: TuneTask, trial: int, values) -> TrialResult:
    """Mean cost of the gains ``values`` (in ``task.gains`` order) over every scenario and draw."""
    gains = {g.name: float(v) for g, v in zip(task.gains, values)}
    try:
        cfg = with_gains(task.base, gains)
    except ConfigError as err:
        return TrialResult(trial, gains, task.cost.diverged_cost, {}, [{"error": str(err)}], 1)
    evals = []
    for study in task.studies:
        entry = study.controllers[0]
        tuned = replace(study, controllers=(replace(entry, config=cfg),))
        start = study.scenario.scenario.metrics_start
        window = study.duration - (start if start < study.duration else 0.0)
        # a scenario's draws are lanes of one batched-kernel call (same results as run by run)
        rows, _ = simulate_runs(tuned, [run for run, _ in task.draws], [seed for _, seed in task.draws])
        for (run, _), row in zip(task.draws, rows):
            terms = run_cost(row, task.cost, study.duration, window)
            evals.append({"scenario": study.scenario.name, "run": run, "status": row["status"], **terms})
    costs = [e["cost"] for e in evals]
    keys = [k for k in evals[0] if k not in ("scenario", "run", "status")]
    mean_terms = {k: float(np.nanmean([e[k] for e in evals])) if any(math.isfinite(e[k]) for e in evals)
                  else math.nan for k in keys}
    failed = sum(1 for e in evals if e["status"] not in COMPLETED)
    return TrialResult(trial, gains, float(np.mean(costs)), mean_terms, evals, failed)


def _evaluate_job(task: TuneTask, trial: int, values) -> TrialResult:
    return evaluate(task, trial, values)


# --------------------------------------------------------------------------- search
@dataclass(frozen=True)
class TuneSetup:
    """A validated tuning problem (everything checked before any run)."""

    task: TuneTask
    controller_name: str
    scenarios: tuple[str, ...]
    seed: int
    budget: int
    batch: int
    vehicle: object


def make_tuning(scenarios, controller: str, budget: int, seed: int = 0, gains: str | None = None,
                factor: float = 4.0, draws: int = 1, vary=(), duration: float | None = None,
                cost: TuneCost | None = None, batch: int = 8) -> TuneSetup:
    """Validate a tuning problem: scenarios (same vehicle), controller, gains, draws, cost."""
    if not scenarios:
        raise ConfigError("tune: give at least one scenario")
    if budget < 2:
        raise ConfigError(f"--budget {budget}: must be >= 2 (trial 0 is the starting gains)")
    if draws < 1:
        raise ConfigError(f"--draws {draws}: must be >= 1")
    if batch < 1:
        raise ConfigError(f"--batch {batch}: must be >= 1")
    studies = []
    for sc in scenarios:
        st = make_study(sc, seed, vary, [controller], duration)
        studies.append(st)
    names = {st.vehicle.name for st in studies}
    if len(names) > 1:
        raise ConfigError(f"tune: the scenarios use different vehicles {sorted(names)}; a controller is tuned "
                          f"for one vehicle")
    base = studies[0].controllers[0].config
    for st in studies[1:]:
        if st.controllers[0].config.model_dump() != base.model_dump():
            raise ConfigError(f"tune: scenario '{st.scenario.name}' changes the controller (control_period or "
                              f"switching override); tune over scenarios that run it unchanged")
    ranges = parse_gains(gains, base, factor)
    seeds = run_seeds(seed, draws)
    task = TuneTask(base, ranges, tuple(studies), tuple((i, int(s)) for i, s in enumerate(seeds)),
                    cost or TuneCost())
    return TuneSetup(task, controller, tuple(st.scenario.name for st in studies), int(seed), int(budget),
                     int(batch), studies[0].vehicle)


@dataclass
class TuneResult:
    setup: TuneSetup
    trials: list  # TrialResult, in trial order
    best: TrialResult
    start: TrialResult
    best_config: ControllerBase
    wall_time: float = 0.0
    #: why the search stopped before its budget (Ctrl-C, SIGTERM); "" if it did not
    interrupted: str = ""


def run_tuning(setup: TuneSetup, executor, progress: bool = True) -> TuneResult:
    """The search (module doc) on ``executor``; returns every trial and the best.

    Ctrl-C or SIGTERM ends the search: the trials finished so far are returned
    (``interrupted`` says why); with none finished, KeyboardInterrupt propagates.
    """
    import optuna
    from tqdm import tqdm

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    task = setup.task
    dists = {g.name: optuna.distributions.FloatDistribution(g.low, g.high, log=g.log) for g in task.gains}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=setup.seed, multivariate=True, constant_liar=True,
                                             n_startup_trials=max(2, min(10, setup.budget // 5)))
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial({g.name: g.start for g in task.gains})
    t0 = time.perf_counter()
    results: list[TrialResult] = []
    bar = tqdm(total=setup.budget, desc=f"tune {setup.controller_name}", unit="trial", disable=not progress,
               dynamic_ncols=True)
    best = math.inf
    interrupted, got, trials = "", {}, []
    try:
        while len(results) < setup.budget:
            deliver_deferred()  # a Ctrl-C that landed in a finaliser (core/interrupts.py) stops here
            n = min(setup.batch, setup.budget - len(results))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                trials = [study.ask(dists) for _ in range(n)]
            jobs = [(t.number, [t.params[g.name] for g in task.gains]) for t in trials]
            got = {}
            for job, out in executor.map_unordered(_evaluate_job, task, jobs):
                if isinstance(out, BaseException):
                    gains = {g.name: v for g, v in zip(task.gains, job[1])}
                    out = TrialResult(job[0], gains, task.cost.diverged_cost, {}, [{"error": str(out)}], 1)
                got[job[0]] = out
                bar.update(1)
            for t in trials:  # tell in trial order: the search does not depend on completion order
                r = got[t.number]
                study.tell(t, r.cost)
                results.append(r)
                best = min(best, r.cost)
            bar.set_postfix(best=f"{best:.4g}", start=f"{results[0].cost:.4g}", refresh=False)
            got, trials = {}, []
    except KeyboardInterrupt as err:
        interrupted = str(err) or "interrupted"
        results += [got[t.number] for t in trials if t.number in got and got[t.number] not in results]
        results.sort(key=lambda r: r.trial)
        if not results or results[0].trial != 0:
            raise
    finally:
        bar.close()
    start = results[0]
    best_trial = min(results, key=lambda r: (r.cost, r.trial))
    desc = (f"{task.base.controller.description} -- tuned by hybridauv tune on {', '.join(setup.scenarios)} "
            f"(seed {setup.seed}, {setup.budget} trials)")
    best_cfg = with_gains(task.base, best_trial.gains, desc)
    return TuneResult(setup, results, best_trial, start, best_cfg, time.perf_counter() - t0, interrupted)


# --------------------------------------------------------------------------- outputs
def trials_table(result: TuneResult):
    """A pandas table of a tuning run's trials: one row per trial, its gains and cost terms."""
    import pandas as pd

    rows = []
    for r in result.trials:
        row = {"trial": r.trial, "cost": r.cost, "failed_evaluations": r.failed}
        row.update({f"gain.{k}": v for k, v in r.gains.items()})
        row.update({f"mean.{k}": v for k, v in r.terms.items() if k != "cost"})
        rows.append(row)
    return pd.DataFrame(rows)


def plot_cost_history(result: TuneResult, path, formats=("png",)):
    """The cost of every trial against its number, and the best so far (a figure at ``path``)."""
    from ..analysis.figures import save_figure
    from matplotlib.figure import Figure

    costs = np.array([r.cost for r in result.trials])
    fig = Figure(figsize=(8, 4.2))
    ax = fig.subplots()
    trial = np.arange(costs.size)
    ok = costs < result.setup.task.cost.diverged_cost
    ax.scatter(trial[ok], costs[ok], s=14, color="tab:blue", label="trial cost")
    if (~ok).any():
        top = costs[ok].max() if ok.any() else result.setup.task.cost.diverged_cost
        ax.scatter(trial[~ok], np.full(int((~ok).sum()), top), marker="x", color="tab:red",
                   label="diverged / failed (plotted at the top)")
    ax.step(trial, np.minimum.accumulate(costs), where="post", color="k", linewidth=1.5, label="best so far")
    ax.axhline(result.start.cost, color="tab:orange", linestyle="--", label=f"start gains ({result.start.cost:.4g})")
    if ok.any() and costs[ok].max() / max(costs[ok].min(), 1e-12) > 20:
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("cost J (mean over scenarios and draws)")
    ax.set_title(f"tune {result.setup.controller_name} on {', '.join(result.setup.scenarios)}: best "
                 f"{result.best.cost:.4g} (trial {result.best.trial}) vs start {result.start.cost:.4g}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, formats)


def compare_runs(result: TuneResult):
    """Each tuning scenario run as ``hybridauv run`` runs it, with the start and the best gains.

    Returns (metrics table, {scenario: (start RunResult, best RunResult)}).
    """
    import pandas as pd

    from ..analysis.report import dof_metrics
    from ..scenarios.runner import run_variant
    from ..scenarios.schema import Variant
    from .montecarlo import actuator_usage

    rows, runs = [], {}
    for study in result.setup.task.studies:
        sc = study.scenario
        pair = []
        for label, cfg in (("start", result.setup.task.base), ("tuned", result.best_config)):
            r = run_variant(sc, study.vehicle, Variant(label=label, controller="given"), cfg, study.duration)
            pair.append(r)
            row = {"scenario": sc.name, "gains": label, "status": "diverged" if r.diverged else "ok"}
            if not r.diverged:
                for dof in DOF_SIGNALS:
                    m = dof_metrics(sc, r, dof)
                    for k in ("iae", "rms_error", "max_abs_error"):
                        row[f"{dof}_{k}"] = m[k]
                row.update(actuator_usage(r.log, study.command_limits))
            rows.append(row)
        runs[sc.name] = tuple(pair)
    return pd.DataFrame(rows), runs


def plot_comparison(result: TuneResult, runs: dict, path, formats=("png",)):
    """The tuned and the starting controller's runs on the same axes (a figure at ``path``)."""
    from ..analysis.figures import save_figure
    from matplotlib.figure import Figure

    scen = list(runs)
    fig = Figure(figsize=(11, 3.3 * len(scen)))
    axes = fig.subplots(len(scen), 2, squeeze=False)
    sig = {"speed": ("u", "u_d", 1.0, "u [m/s]"), "depth": ("z", "z_d", 1.0, "depth z [m]"),
           "heading": ("psi", "psi_d", 180 / math.pi, "heading [deg]")}
    for i, name in enumerate(scen):
        study = next(s for s in result.setup.task.studies if s.scenario.name == name)
        for j, panel in enumerate(study.scenario.scenario.panels):
            ax = axes[i][j]
            y, ref, f, lab = sig[panel]
            start, tuned = runs[name]
            ax.plot(start.log.t, start.log[ref] * f, "k:", label="reference")
            ax.plot(start.log.t, start.log[y] * f, color="tab:orange", label="start gains")
            ax.plot(tuned.log.t, tuned.log[y] * f, color="tab:blue", label="tuned gains")
            if panel == "depth":
                ax.invert_yaxis()
            ax.set_ylabel(lab)
            ax.set_xlabel("t [s]")
            ax.set_title(name, fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, formats)


def comparison_markdown(result: TuneResult, table) -> str:
    """The tuning report's comparison of the tuned and the starting controller (Markdown)."""
    s = result.setup
    lines = [f"# Tuning {s.controller_name} on {', '.join(s.scenarios)}", "",
             f"Optuna TPE, seed {s.seed}, {s.budget} trials in batches of {s.batch}; "
             f"{len(s.task.draws)} draw(s) per scenario"
             + (f" under {', '.join(f'`{d}`' for d in s.task.studies[0].perturbations.describe())}"
                if s.task.studies[0].perturbations.items else "") + ".", "",
             f"Cost: sum over speed, heading, depth of mean|error| / scale (scales {s.task.cost.speed_scale} m/s, "
             f"{s.task.cost.heading_scale} rad, {s.task.cost.depth_scale} m) + {s.task.cost.effort_weight} x "
             f"command travel (actuator ranges per 100 s); diverged run: {s.task.cost.diverged_cost}.", "",
             f"**Cost: start {result.start.cost:.5g}, tuned {result.best.cost:.5g} "
             f"({100 * (result.best.cost / result.start.cost - 1):+.1f} %)**, best trial {result.best.trial}.", "",
             "| gain | start | tuned | range |", "|---|---|---|---|"]
    for g in s.task.gains:
        lines.append(f"| {g.name} | {g.start:.5g} | {result.best.gains[g.name]:.5g} | {g.low:.4g} .. {g.high:.4g} |")
    lines += ["", "## Cost terms (mean over the tuning evaluations)", "", "| term | start | tuned |", "|---|---|---|"]
    for k in result.start.terms:
        if k == "cost":
            continue
        lines.append(f"| {k} | {result.start.terms.get(k, math.nan):.5g} | {result.best.terms.get(k, math.nan):.5g} |")
    lines += ["", "## Each scenario as `hybridauv run` runs it", ""]
    cols = [c for c in table.columns if c not in ("scenario", "gains")]
    lines += ["| scenario | gains | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for _, r in table.iterrows():
        cells = [f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in cols]
        lines.append(f"| {r['scenario']} | {r['gains']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_tuning_outputs(result: TuneResult, folder, formats=("png",)) -> list[Path]:
    """best_controller.toml, trials.csv, cost_history.png, comparison.{csv,md,png}, tune.json."""
    folder = Path(folder)
    s = result.setup
    header = [f"Tuned by `hybridauv tune {' '.join(s.scenarios)} --controller {s.controller_name} "
              f"--budget {s.budget} --seed {s.seed}`",
              f"cost {result.best.cost:.6g} (start {result.start.cost:.6g}); see comparison.md beside this file",
              f"tuned gains: {', '.join(f'{k} = {v:.6g}' for k, v in result.best.gains.items())}"]
    text = controller_to_toml(result.best_config, header)
    written = [atomic_write(folder / "best_controller.toml", lambda tmp: Path(tmp).write_text(text))]
    trials = trials_table(result)
    written.append(atomic_write(folder / "trials.csv", lambda tmp: trials.to_csv(tmp, index=False)))
    written += plot_cost_history(result, folder / "cost_history.png", formats)
    table, runs = compare_runs(result)
    written.append(atomic_write(folder / "comparison.csv", lambda tmp: table.to_csv(tmp, index=False)))
    md = comparison_markdown(result, table)
    written.append(atomic_write(folder / "comparison.md", lambda tmp: Path(tmp).write_text(md)))
    written += plot_comparison(result, runs, folder / "comparison.png", formats)
    meta = {"scenarios": list(s.scenarios), "controller": s.controller_name, "seed": s.seed, "budget": s.budget,
            "batch": s.batch, "draws": len(s.task.draws), "cost": s.task.cost.model_dump(),
            "perturbations": s.task.studies[0].perturbations.describe(),
            "gains": [g.__dict__ for g in s.task.gains], "start_cost": result.start.cost,
            "best_cost": result.best.cost, "best_trial": result.best.trial, "best_gains": result.best.gains,
            "wall_time_s": result.wall_time}
    js = json.dumps(meta, indent=1)
    written.append(atomic_write(folder / "tune.json", lambda tmp: Path(tmp).write_text(js)))
    return written
