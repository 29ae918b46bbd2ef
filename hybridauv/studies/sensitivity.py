"""How much each verdict owes to the derived constants of the gain procedure.

For every derived constant of :class:`hybridauv.studies.design.DerivedFactors` and each
factor in :data:`FACTORS` (x0.5, x2), the procedure designs all three controllers of the
scenarios' vehicle with that one constant scaled, the paper's figure experiments are rerun
with them (same overrides: switching mode, switch speed, control period), and every claim
is judged again, the speed sweep's claims too (its controllers re-designed the same way).
:func:`sensitivity_table` gives, per claim, the nominal verdict and the
verdicts that differ; :func:`sensitivity_section` the markdown the report and
``docs/control.md`` include (``hybridauv sensitivity --out DIR`` writes it).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

from ..analysis.report import claims_for_variants, evaluate_claims, run_metrics
from ..control.laws import controller_from_mapping, law_kinds
from ..core.provenance import source_fingerprint
from ..scenarios.runner import prepare, run_variant
from ..scenarios.schema import builtin_scenarios, load_scenario
from ..core.files import atomic_write_text
from ..simulation.plant import build_plant
from ..vehicle.forms import load_vehicle
from .design import DerivedFactors, design_mappings
from .sweep import NAME as SWEEP_NAME, VEHICLE as SWEEP_VEHICLE, run_sweep, sweep_claims

__all__ = ["FACTORS", "PROVENANCE", "SHIPPED", "SensitivityRow", "sensitivity_settings", "sensitivity_table",
           "sensitivity_section", "write_sensitivity", "stored_sensitivity_section"]

FACTORS = (0.5, 2.0)
PROVENANCE = "sensitivity.json"
#: The study as last measured by the project (``hybridauv sensitivity --out`` this folder),
#: shown by ``reproduce`` when its output folder holds no study of its own.
SHIPPED = Path(__file__).resolve().parent / "data" / "sensitivity"


@dataclass(frozen=True)
class SensitivityRow:
    scenario: str
    claim: str
    nominal: str
    verdicts: dict  # "constant x factor" -> verdict


def _verdicts(scenarios, factors: DerivedFactors | None, with_sweep: bool = False) -> dict[tuple[str, str], str]:
    """(scenario, claim text) -> verdict, with the controllers designed under ``factors``
    (None: the shipped controllers); ``with_sweep``: the speed sweep's claims too."""
    out = {}
    designed = {}
    for sc in scenarios:
        vehicle, configs, duration = prepare(sc)
        plant = build_plant(vehicle)
        if factors is not None and vehicle.name not in designed:
            designed[vehicle.name] = design_mappings(vehicle, None, factors)
        results = []
        for variant, cfg in configs:
            if factors is not None and variant.controller in law_kinds():
                data = dict(designed[vehicle.name][cfg.kind])
                data["switching"] = cfg.switching.model_dump()
                data["controller"] = cfg.controller.model_dump()
                cfg = controller_from_mapping(data, f"{cfg.kind} with {factors}")
            results.append(run_variant(sc, vehicle, variant, cfg, duration, plant))
        rows = run_metrics(sc, results)
        diverged = {r.label: r.diverged for r in results if r.diverged}
        scoped = sc.model_copy(update={"claims": claims_for_variants(sc, {r.label for r in results})})
        for c in evaluate_claims(scoped, rows, diverged, {r.label: r.config for r in results}):
            out[(sc.name, c.claim.text)] = c.verdict
    if with_sweep:
        configs = None
        if factors is not None:  # the same design as the figures' when they fly the same vehicle
            maps = designed.get(SWEEP_VEHICLE) or design_mappings(load_vehicle(SWEEP_VEHICLE), None, factors)
            configs = {kind: controller_from_mapping(dict(data), f"{kind} with {factors}")
                       for kind, data in maps.items() if kind in law_kinds()}
        for c in sweep_claims(run_sweep(configs=configs)):
            out[(SWEEP_NAME, c.claim.text)] = c.verdict
    return out


def sensitivity_settings() -> list[tuple[str, DerivedFactors | None]]:
    """(label, factors) of each setting the study judges every claim with: the nominal
    procedure (None), then each derived constant x each of :data:`FACTORS`."""
    return [("nominal", None)] + [(f"{name} x{f:g}", replace(DerivedFactors(), **{name: f}))
                                  for name in DerivedFactors.names() for f in FACTORS]


def sensitivity_table(scenario_names=None, duration: float | None = None, progress=None,
                      workers: int = 1, sweep: bool | None = None) -> list[SensitivityRow]:
    """Every claim's verdict nominally and under x0.5, x2 of each derived constant; the
    variations run on ``workers`` forked processes (same verdicts on any number).
    ``sweep``: judge the speed sweep's claims too (default: when every figure experiment
    is judged at full length)."""
    names = scenario_names or [n for n in builtin_scenarios() if n.startswith("fig")]
    sweep = (scenario_names is None and duration is None) if sweep is None else sweep
    scenarios = [load_scenario(n).with_duration(duration) for n in names]
    settings = sensitivity_settings()
    tasks = [(scenarios, label, factors, sweep) for label, factors in settings]
    verdicts = {}
    if workers <= 1:
        for task in tasks:
            label, verdicts[label] = _judged(task)
            if progress:
                progress(label)
    else:
        from .forked import ForkedWorkers

        with ForkedWorkers(_judged, workers) as pool:
            for _, (label, result) in pool.results(tasks):
                verdicts[label] = result
                if progress:
                    progress(label)
    nominal = verdicts.pop("nominal")
    varied = {label: verdicts[label] for label, _ in settings[1:]}
    return [SensitivityRow(sc, text, verdict, {k: v[(sc, text)] for k, v in varied.items() if (sc, text) in v})
            for (sc, text), verdict in nominal.items()]


def _judged(task):
    scenarios, label, factors, sweep = task
    return label, _verdicts(scenarios, factors, sweep)


def sensitivity_section(rows: list[SensitivityRow]) -> str:
    """Markdown: one line per claim, its nominal verdict and every variation that changes it."""
    labels = sorted({k for r in rows for k in r.verdicts})
    stable = sum(1 for r in rows if all(v == r.nominal for v in r.verdicts.values()))
    lines = ["## Sensitivity of the verdicts to the derived constants", "",
             f"Each derived constant of the gain procedure x0.5 and x2 ({len(labels)} variations, "
             f"`hybridauv sensitivity`); {stable} of {len(rows)} verdicts never change.", "",
             "| experiment | claim | verdict | changed under |", "|---|---|---|---|"]
    for r in rows:
        changed = [f"{k}: {v}" for k, v in sorted(r.verdicts.items()) if v != r.nominal]
        lines.append(f"| {r.scenario} | {r.claim} | {r.nominal} | {'; '.join(changed) or 'none'} |")
    return "\n".join(lines) + "\n"


def write_sensitivity(out: Path, rows: list[SensitivityRow], duration: float | None = None) -> list[Path]:
    """``sensitivity.md``, ``sensitivity.csv`` (scenario, claim, variation, verdict) and
    ``sensitivity.json`` (the source fingerprint it ran on, when, the duration) in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_lines = ["scenario,claim,variation,verdict"]
    for r in rows:
        for k, v in [("nominal", r.nominal)] + sorted(r.verdicts.items()):
            csv_lines.append(",".join(f'"{x}"' for x in (r.scenario, r.claim.replace('"', "'"), k, v)))
    provenance = {"fingerprint": source_fingerprint(), "written": time.strftime("%Y-%m-%d", time.gmtime()),
                  "duration": duration}
    return [atomic_write_text(out / "sensitivity.md", sensitivity_section(rows)),
            atomic_write_text(out / "sensitivity.csv", "\n".join(csv_lines) + "\n"),
            atomic_write_text(out / PROVENANCE, json.dumps(provenance, indent=1) + "\n")]


def stored_sensitivity_section(*folders: Path) -> str:
    """The report's sensitivity section from the first of ``folders`` that holds a written
    study (:func:`write_sensitivity`), with where and on which version it was measured; if
    none does, a section that says so and how to run it."""
    for folder in folders:
        table, meta = Path(folder) / "sensitivity.md", Path(folder) / PROVENANCE
        if table.is_file() and meta.is_file():
            provenance = json.loads(meta.read_text())
            return table.read_text() + "\n" + _provenance_note(Path(folder), provenance) + "\n"
    return ("## Sensitivity of the verdicts to the derived constants\n\n"
            "No stored study found. `hybridauv sensitivity --out OUT/sensitivity` (about two and a half minutes on 2 cores) re-judges "
            "every claim with each derived constant of the gain procedure x0.5 and x2; a later `reproduce` into "
            "the same folder includes its table here.\n")


def _provenance_note(folder: Path, provenance: dict) -> str:
    current = source_fingerprint()
    when = provenance.get("written", "an unknown date")
    span = ("full-length runs" if provenance.get("duration") is None
            else f"runs shortened to {provenance['duration']:g} s")
    if provenance.get("fingerprint") == current:
        version = f"on this version of the code and data (source fingerprint {current})"
    else:
        version = (f"on an **earlier version** of the code or data (source fingerprint "
                   f"{provenance.get('fingerprint')}, this version {current}): the verdicts above this section are "
                   "this version's, the table may be out of date; `hybridauv sensitivity --out OUT/sensitivity` "
                   "(about two and a half minutes on 2 cores) measures it again")
    return f"Measured by `hybridauv sensitivity` on {when}, {span}, {version}. Table: `{folder}`."
