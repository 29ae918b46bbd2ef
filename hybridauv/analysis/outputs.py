"""Writing experiments to a results folder: data, figures, metrics, claims, report.

Every file is written atomically (temporary name, then rename). A folder keeps a
``manifest.json`` of the files hybridauv wrote there; files of an earlier run that the new
run does not produce are removed, so a folder never mixes two runs silently. Files that
hybridauv did not write are left alone.
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..core.files import atomic_write_text, write_batch
from .faults import compares_faults, fault_rows, fault_section
from .figures import plot_experiment, plot_robustness, plot_stability_margin
from .health import RunHealth, result_health, unhealthy_count, unhealthy_title
from .verdicts import robustness_label
from .report import (
    EQ16_NOTE,
    ClaimResult,
    MetricRow,
    claims_for_variants,
    evaluate_claims,
    markdown_metrics_table,
    reading_outcome,
    report_markdown,
    run_metrics,
    scenario_section,
)

__all__ = ["MANIFEST", "Timings", "ExperimentOutput", "health_column", "run_configs",
           "write_experiment", "experiment_health", "claims_wide_csv", "robustness_rows", "stability_margins", "margin_rows",
           "write_robustness_figure", "write_reproduction"]

MANIFEST = "manifest.json"


@dataclass
class Timings:
    """Wall time by kind of work, s."""

    simulation: float = 0.0
    figures: float = 0.0
    files: float = 0.0
    metrics: float = 0.0
    #: simulation and metrics of the second reading (e.g. reset start), in the writers
    second_reading: float = 0.0
    extra: dict = field(default_factory=dict)


@dataclass
class ExperimentOutput:
    scenario: str
    rows: list[MetricRow]
    claims: list[ClaimResult]
    files: list[Path]
    section: str
    #: the same claims under each other reading of the paper that applies to the scenario:
    #: (reading name, axis title, results in claim order) (hybridauv.studies.readings)
    readings: list[tuple[str, str, list[ClaimResult]]] = field(default_factory=list)
    #: the health of every run (hybridauv.analysis.health)
    health: list[RunHealth] = field(default_factory=list)

    @property
    def unhealthy(self) -> int:
        return unhealthy_count(self.health)

    @property
    def labels(self) -> list[str]:
        """The robustness label of each claim over the readings (verdicts.robustness_label)."""
        return [robustness_label(c.verdict, [reading_outcome(axis, claims[i], name) for name, axis, claims in self.readings])
                for i, c in enumerate(self.claims)]


def health_column(outputs) -> dict[tuple[str, str], str]:
    """(scenario, variant) -> the ``health`` cell of metrics.csv: ``ok``, ``not checked`` or
    the failed checks. A variant of several runs (the sweep's ``msc@3`` has a depth and a
    heading run, labelled ``msc@3/depth``...) joins theirs."""
    out: dict[tuple[str, str], list[str]] = {}
    for o in outputs:
        for h in o.health:
            out.setdefault((o.scenario, h.label.split("/")[0]), []).append(
                h.summary if "/" not in h.label or h.healthy or h.skipped else
                ";".join(f"{f.key}@{h.label.split('/', 1)[1]}" for f in h.failures))
    cells = {}
    for key, parts in out.items():
        bad = [p for p in parts if p not in ("ok", "not checked")]
        cells[key] = ";".join(bad) if bad else ("ok" if "ok" in parts else "not checked")
    return cells


def _rows_csv(rows: list[MetricRow], health: dict[tuple[str, str], str] | None = None) -> str:
    """Long-format metrics; ``health``: (scenario, variant) -> the run's health cell."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["scenario", "variant", "controller", "dof", "metric", "value", "unit", "health"])
    health = health or {}
    for r in rows:
        w.writerow([r.scenario, r.variant, r.controller, r.dof, r.metric, repr(r.value), r.unit,
                    health.get((r.scenario, r.variant), "")])
    return buf.getvalue()


def _claims_csv(claims: list[ClaimResult], reading: str = "") -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["scenario", "reading", "panel", "claim", "dof", "metric", "kind", "verdict", "evidence", "reason",
                "flag"])
    for c in claims:
        w.writerow([c.scenario, reading, c.claim.panel, c.claim.text, c.claim.dof, c.claim.metric, c.kind, c.verdict,
                    c.evidence, c.reason, c.flag])
    return buf.getvalue()


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name.strip().lower())


def run_configs(results) -> dict:
    """Variant label -> the controller that ran (for the identical-law check of the claims)."""
    return {r.label: r.config for r in results}


def write_experiment(scenario, results, folder: Path, timings: Timings, formats=("png", "svg"),
                     relative_to: Path | None = None, readings=()) -> ExperimentOutput:
    """Data (CSV + Parquet per variant), the figure, metrics and claims of one scenario.

    ``readings``: (name, axis title, judge) per other reading of the paper
    (hybridauv.studies.readings.reading_judges): ``judge(scenario, results, rows, timings)``
    runs what the reading changes and gives (rows, claims), or None where it does not apply;
    its metrics and claims are written as ``metrics_<name>.csv`` / ``claims_<name>.csv`` and
    shown beside the nominal ones, with each claim's robustness label.

    No ``formats``: no figures (an interrupted run writes its data at once). If writing
    fails, the files this call wrote are removed and the manifest lists what is left of
    the earlier run (marked incomplete): the folder never holds files of a failed write
    outside its manifest.
    """
    folder.mkdir(parents=True, exist_ok=True)
    before = {p.name for p in folder.iterdir()}
    written: list[Path] = []
    try:
        with write_batch():  # the folder's files fsynced together, put in place at the end
            output = _write_experiment(scenario, results, folder, timings, formats, relative_to, written, readings)
            t0 = time.perf_counter()
        timings.files += time.perf_counter() - t0
        return output
    except BaseException as err:
        _discard_failed_write(folder, before, written, err)
        raise


def experiment_health(scenario, results) -> list[RunHealth]:
    """The health checks of every run of ``scenario`` (hybridauv.analysis.health)."""
    from ..vehicle.forms import load_vehicle

    max_depth = float(load_vehicle(scenario.scenario.vehicle).envelope.max_depth)
    return [result_health(r, max_depth) for r in results]


def _write_experiment(scenario, results, folder, timings, formats, relative_to, written, readings) -> ExperimentOutput:
    t0 = time.perf_counter()
    health = experiment_health(scenario, results)
    unhealthy = unhealthy_count(health)
    timings.metrics += time.perf_counter() - t0
    t0 = time.perf_counter()
    for r in results:
        written.append(r.log.write_csv(folder / f"{r.label}.csv"))
        written.append(r.log.write_parquet(folder / f"{r.label}.parquet"))
    # The CSV headers are bare names (t, x, y, z, ...); their units are listed here.
    units = {"t": "s", **results[0].log.units} if results else {}
    written.append(atomic_write_text(folder / "signals.csv",
                                     "signal,unit\n" + "".join(f"{k},{v}\n" for k, v in units.items())))
    timings.files += time.perf_counter() - t0
    t0 = time.perf_counter()
    figs = plot_experiment(scenario, results, folder / "figure", formats, unhealthy) if formats else []
    written += figs
    timings.figures += time.perf_counter() - t0
    margins = stability_margins(scenario, results)
    if margins and formats:
        t0 = time.perf_counter()
        figs += plot_stability_margin(margins, f"{scenario.name}: eq. 16 force-balance margin (positive = holds)",
                                      folder / "eq16_margin", formats)
        written += figs[-len(formats):]
        timings.figures += time.perf_counter() - t0
    t0 = time.perf_counter()
    rows = run_metrics(scenario, results)
    if compares_faults(scenario):
        from ..vehicle.forms import load_vehicle

        rows += fault_rows(scenario, results, load_vehicle(scenario.scenario.vehicle))
    for label, mg in margins.items():
        rows += margin_rows(scenario.name, label, mg)
    diverged = {r.label: r.stopped for r in results if r.stopped}
    scenario_for_claims = scenario.model_copy(update={"claims": claims_for_variants(scenario, {r.label for r in results})})
    claims = evaluate_claims(scenario_for_claims, rows, diverged, run_configs(results))
    timings.metrics += time.perf_counter() - t0
    judged = []
    for name, axis, judge in (readings if scenario_for_claims.claims else ()):
        got = judge(scenario_for_claims, results, rows, timings)
        if got is None:
            continue
        other_rows, other_claims = got
        judged.append((name, axis, other_claims))
        written.append(atomic_write_text(folder / f"metrics_{_slug(name)}.csv", _rows_csv(other_rows)))
        written.append(atomic_write_text(folder / f"claims_{_slug(name)}.csv", _claims_csv(other_claims, name)))
    t0 = time.perf_counter()
    output = ExperimentOutput(scenario.name, rows, claims, written, "", judged, health)
    written.append(atomic_write_text(folder / "metrics.csv", _rows_csv(rows, health_column([output]))))
    written.append(atomic_write_text(folder / "metrics.md", markdown_metrics_table(rows) + "\n"))
    written.append(atomic_write_text(folder / "claims.csv", _claims_csv(claims)))
    pngs = [p for p in figs if p.suffix == ".png"]
    local = scenario_section(scenario, rows, claims, [p.name for p in pngs], diverged, judged, health)
    if compares_faults(scenario):
        local += "\n" + fault_section(scenario, rows, diverged)
    written.append(atomic_write_text(folder / "report.md", local + "\n"))
    base = relative_to or folder
    section = scenario_section(scenario, rows, claims, [str(p.relative_to(base)) for p in pngs], diverged,
                               judged, health)
    if compares_faults(scenario):
        section += "\n" + fault_section(scenario, rows, diverged)
    _replace_manifest(folder, written, health)
    timings.files += time.perf_counter() - t0
    output.section = section
    return output


def stability_margins(scenario, results) -> dict[str, dict]:
    """Eq. 16 margin along every completed MSC run (with the true model of the run).

    Matrix-form vehicles only: eq. 16 needs M, C(nu), D(nu) as matrices.
    """
    from ..simulation.closed_loop import eq16_margin_of_log
    from ..vehicle.forms import has_matrices, load_vehicle

    msc_runs = [r for r in results if r.controller == "msc" and r.config is not None and not r.stopped]
    vehicle = load_vehicle(scenario.scenario.vehicle)
    if not msc_runs or not has_matrices(vehicle):
        return {}
    return {r.label: eq16_margin_of_log(r.log, vehicle, r.config) for r in msc_runs}


def margin_rows(scenario: str, label: str, margin: dict) -> list[MetricRow]:
    """Summary of an eq. 16 margin: the share of the run where it holds, and its minimum."""
    m = margin["margin"]
    return [MetricRow(scenario, label, "msc", "all", "eq16_holds_fraction", float((m > 0).mean()), "1"),
            MetricRow(scenario, label, "msc", "all", "eq16_min_margin", float(m.min()), "1"),
            MetricRow(scenario, label, "msc", "all", "eq16_final_margin", float(m[-1]), "1")]


def _replace_manifest(folder: Path, written: list[Path], health: list[RunHealth] | None = None) -> None:
    """Record what this run wrote (and the ``health`` of its runs); delete what an earlier run
    of ours wrote and this did not."""
    manifest = folder / MANIFEST
    names = sorted({p.name for p in written})
    if manifest.is_file():
        try:
            old = json.loads(manifest.read_text()).get("files", [])
        except (json.JSONDecodeError, AttributeError):
            old = []
        for stale in set(old) - set(names):
            target = folder / stale
            if target.is_file() and target.parent == folder:
                target.unlink()
    record = {"files": names, "written": time.strftime("%Y-%m-%dT%H:%M:%S")}
    if health is not None:
        record["health"] = {h.label: h.as_dict() for h in health}
    atomic_write_text(manifest, json.dumps(record, indent=1) + "\n")


def _discard_failed_write(folder: Path, before: set[str], written: list[Path], err: BaseException) -> None:
    """After a failed write: remove the files it created or replaced; list what is left."""
    ours = {p.name for p in written} | ({p.name for p in folder.iterdir()} - before)
    for name in ours - {MANIFEST}:
        target = folder / name
        if target.is_file() and not target.name.startswith("."):
            target.unlink()
    manifest = folder / MANIFEST
    try:
        old = json.loads(manifest.read_text()).get("files", []) if manifest.is_file() else []
    except (OSError, json.JSONDecodeError, AttributeError):
        old = []
    left = sorted(n for n in old if (folder / n).is_file())
    reason = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
    try:
        atomic_write_text(manifest, json.dumps({"files": left, "incomplete": f"the last write failed ({reason})",
                                                "written": time.strftime("%Y-%m-%dT%H:%M:%S")}, indent=1) + "\n")
    except OSError:
        pass  # the folder itself is failing; the original error says why


def claims_wide_csv(outputs: list[ExperimentOutput]) -> str:
    """One row per claim: its robustness label, its nominal verdict and evidence, then one
    ``verdict: <reading>`` column per reading of the paper ("" where it does not apply)."""
    names = list(dict.fromkeys(name for o in outputs for name, _, _ in o.readings))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["scenario", "panel", "claim", "dof", "metric", "kind", "label", "verdict", "evidence", "reason", "flag"]
               + [f"verdict: {n}" for n in names])
    for o in outputs:
        by_name = {name: claims for name, _, claims in o.readings}
        for i, (c, label) in enumerate(zip(o.claims, o.labels)):
            w.writerow([c.scenario, c.claim.panel, c.claim.text, c.claim.dof, c.claim.metric, c.kind, label,
                        c.verdict, c.evidence, c.reason, c.flag]
                       + [by_name[n][i].verdict if n in by_name else "" for n in names])
    return buf.getvalue()


def robustness_rows(outputs: list[ExperimentOutput]) -> tuple[list[tuple[str, list[str]]], list[str]]:
    """The robustness figure's rows (claim, verdict per reading, "" where it does not
    apply) and columns ("nominal", then every other reading)."""
    names = list(dict.fromkeys(name for o in outputs for name, _, _ in o.readings))
    rows = []
    for o in outputs:
        by_name = {name: claims for name, _, claims in o.readings}
        for i, c in enumerate(o.claims):
            text = c.claim.text if len(c.claim.text) <= 70 else c.claim.text[:67] + "..."
            rows.append((f"{o.scenario}: {text}", [c.verdict] + [by_name[n][i].verdict if n in by_name else ""
                                                                 for n in names]))
    return rows, ["nominal"] + names


def write_robustness_figure(outputs: list[ExperimentOutput], out: Path, timings: Timings,
                            formats=("png",)) -> list[Path]:
    """The reproduction's robustness figure (claims x readings, ``out / robustness.<format>``;
    none without ``formats`` or claims) from ``outputs``: every output with claims, in the
    report's order (outputs without claims add no row)."""
    if not (formats and any(o.claims for o in outputs)):
        return []
    t0 = time.perf_counter()
    figures = plot_robustness(*robustness_rows(outputs), out / "robustness", formats)
    timings.figures += time.perf_counter() - t0
    return figures


def write_reproduction(outputs: list[ExperimentOutput], out: Path, timings: Timings, header: str,
                       formats=("png",), robustness_figures: list[Path] | None = None) -> list[Path]:
    """The top-level report, metrics and claims of a whole reproduction, and the robustness
    figure (claims x readings, ``robustness.<format>``; none without ``formats``):
    ``robustness_figures``, when :func:`write_robustness_figure` made it already (from the
    same claims), else made here."""
    claims = [c for o in outputs for c in o.claims]
    rows = [r for o in outputs for r in o.rows]
    # The other readings of each claim, aligned with ``claims``: name -> (axis, result).
    readings_of_claims = [{name: (axis, theirs[i]) for name, axis, theirs in o.readings}
                          for o in outputs for i in range(len(o.claims))]
    t0 = time.perf_counter()
    timing_md = ("\n\n## Where the time went\n\n| work | time [s] |\n|---|---|\n"
                 + "".join(f"| {k} | {v:.2f} |\n" for k, v in
                           (("simulation", timings.simulation), ("figures", timings.figures),
                            ("metrics", timings.metrics), ("files", timings.files),
                            ("other readings (simulation and metrics)", timings.second_reading)))
                 + "".join(f"| {k.replace('_', ' ')} (wall) | {v:.2f} |\n" for k, v in timings.extra.items())
                 + "\nThe experiments run on parallel processes: the rows without \"(wall)\" add up those "
                   "processes' time.\n")
    unhealthy = sum(o.unhealthy for o in outputs)
    if unhealthy:  # said in the title: a claim "confirmed" over an unhealthy run is no reproduction
        first, _, rest = header.partition("\n")
        header = first + unhealthy_title(unhealthy) + ("\n" + rest if rest else "")
    figures = (write_robustness_figure(outputs, out, timings, formats) if robustness_figures is None
               else list(robustness_figures))
    shown = next((p.name for p in figures if p.suffix == ".png"), figures[0].name if figures else "")
    robustness = (f"\n\n## Every claim under every reading\n\n![robustness]({shown})\n\nGreen confirmed, red "
                  "contradicted, grey indistinguishable, white not testable here, hatched: the reading does not apply "
                  "to the experiment (`hybridauv/studies/data/readings.toml`).\n") if figures else ""
    text = (report_markdown([o.section for o in outputs], claims, header, EQ16_NOTE, readings_of_claims)
            + robustness + timing_md)
    claims_csv = claims_wide_csv(outputs)
    with write_batch():
        files = [
            atomic_write_text(out / "report.md", text),
            atomic_write_text(out / "metrics.csv", _rows_csv(rows, health_column(outputs))),
            atomic_write_text(out / "claims.csv", claims_csv),
            atomic_write_text(out / "timings.json", json.dumps(asdict(timings), indent=1) + "\n"),
        ] + figures
    timings.files += time.perf_counter() - t0
    return files
