"""How much each verdict owes to the derived constants of the gain procedure.

For every derived constant of :class:`hybridauv.studies.design.DerivedFactors` (the
integral band among them) and each of the constants the procedure fits (:data:`FITTED`: the
MSC's alpha and the rate normalisation), and each factor in :data:`FACTORS` (x0.5, x2), the
procedure designs all three controllers of the scenarios' vehicle with that one constant scaled, the paper's figure experiments are rerun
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
from ..analysis.verdicts import NOT_EVALUATED
from ..control.laws import controller_from_mapping, law_kinds
from ..core.provenance import source_fingerprint
from ..scenarios.runner import prepare, resolve_controller, run_variants
from ..scenarios.schema import builtin_scenarios, load_scenario
from ..core.files import atomic_write_text
from ..simulation.plant import build_plant
from ..vehicle.forms import load_vehicle
from .design import DerivedFactors, design_mappings
from .sweep import NAME as SWEEP_NAME, VEHICLE as SWEEP_VEHICLE, run_sweep, sweep_claims

__all__ = ["FACTORS", "FITTED", "DesignSetting", "claim_verdicts", "provenance_note", "PROVENANCE", "SHIPPED", "SensitivityRow", "sensitivity_settings", "sensitivity_table",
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


#: Constants the procedure fits after its rules (docs/control.md, "T_acc, rate normalisation,
#: alpha"), scaled on the fitted value: the MSC's speed exponents alpha (heave, pitch, yaw)
#: and every law's e_dot normalisation rate_scale of heave, pitch and yaw (surge's is
#: ``surge_rate_scale`` of DerivedFactors).
FITTED = ("alpha", "rate_normalisation")
_FITTED_DOFS = ("heave", "pitch", "yaw")


@dataclass(frozen=True)
class DesignSetting:
    """How a study designs the controllers: the procedure with its derived constants scaled
    (``factors``), then the fitted ``alpha`` (MSC) and ``rate_normalisation`` (every law)
    multiplied (:data:`FITTED`)."""

    factors: DerivedFactors = DerivedFactors()
    alpha: float = 1.0
    rate_normalisation: float = 1.0

    def mappings(self, vehicle) -> dict[str, dict]:
        """Every registered law's controller mapping for ``vehicle`` under this setting."""
        maps = design_mappings(vehicle, None, self.factors)
        for kind, data in maps.items():
            for dof in _FITTED_DOFS:
                section = dict(data[dof])
                if "alpha" in section and self.alpha != 1.0:
                    section["alpha"] = section["alpha"] * self.alpha
                if "rate_scale" in section and self.rate_normalisation != 1.0:
                    section["rate_scale"] = section["rate_scale"] * self.rate_normalisation
                data[dof] = section
        return maps


def claim_verdicts(scenarios, setting: DesignSetting | None, with_sweep: bool = False,
                   vehicle=None, reading=None, why: dict | None = None) -> dict[tuple[str, str], str]:
    """(scenario, claim text) -> verdict, with the controllers designed under ``setting``
    (None: the shipped controllers); ``with_sweep``: the speed sweep's claims too;
    ``vehicle``: fly this vehicle instead of each scenario's (its controllers designed for
    it: ``setting`` None means the nominal procedure then); ``reading``: judge under this
    reading of the paper (:func:`hybridauv.studies.readings.apply_reading`; None: nominal);
    ``why``: filled with (scenario, claim text) -> why a claim is "not evaluated" (the runs
    that stopped and their message, or the claim's evidence)."""
    from .readings import apply_reading, sweep_arguments

    out = {}
    designed = {}
    if vehicle is not None and setting is None:
        setting = DesignSetting()
    runs, of_scenario, flown_by, judged = [], [], {}, []  # judged: each scenario as the reading flies it
    for n, sc in enumerate(scenarios):
        named, configs, duration = prepare(sc)
        flown = named if vehicle is None else vehicle
        if flown.name not in flown_by:
            flown_by[flown.name] = build_plant(flown)
        if setting is not None and named.name not in designed:
            designed[named.name] = setting.mappings(flown)
        chosen = {}
        for variant, cfg in configs:
            if setting is not None and variant.controller in law_kinds():
                data = dict(designed[named.name][cfg.kind])
                data["switching"] = cfg.switching.model_dump()
                data["controller"] = cfg.controller.model_dump()
                cfg = controller_from_mapping(data, f"{cfg.kind} with {setting}")
            chosen[variant.label] = cfg
        if reading is not None:
            sc, chosen = apply_reading(reading, sc, chosen)
        judged.append(sc)
        for variant, _ in configs:
            runs.append((sc, flown, variant, chosen[variant.label], duration, flown_by[flown.name]))
            of_scenario.append(n)
    # Every experiment's runs as lanes of the batched kernel: one kernel call per law (and
    # form), across the experiments (they share vehicle, timing and length).
    results = run_variants(runs)
    for n, sc in enumerate(judged):
        mine = [r for k, r in zip(of_scenario, results) if k == n]
        rows = run_metrics(sc, mine)
        diverged = {r.label: r.diverged for r in mine if r.diverged}
        scoped = sc.model_copy(update={"claims": claims_for_variants(sc, {r.label for r in mine})})
        for c in evaluate_claims(scoped, rows, diverged, {r.label: r.config for r in mine}):
            out[(sc.name, c.claim.text)] = c.verdict
            if why is not None and c.verdict == NOT_EVALUATED:
                why[(sc.name, c.claim.text)] = _not_evaluated_reason(c, diverged)
    if with_sweep:
        configs = None
        if setting is not None:  # the same design as the figures' when they fly the same vehicle
            maps = designed.get(SWEEP_VEHICLE) or setting.mappings(vehicle or load_vehicle(SWEEP_VEHICLE))
            configs = {kind: controller_from_mapping(dict(data), f"{kind} with {setting}")
                       for kind, data in maps.items() if kind in law_kinds()}
        arguments = {"configs": configs}
        if reading is not None:
            shipped = configs or {law: resolve_controller(law, vehicle or load_vehicle(SWEEP_VEHICLE))
                                  for law in law_kinds()}
            arguments = sweep_arguments(reading, shipped)
        for c in sweep_claims(run_sweep(vehicle=vehicle, **arguments)):
            out[(SWEEP_NAME, c.claim.text)] = c.verdict
            if why is not None and c.verdict == NOT_EVALUATED:
                why[(SWEEP_NAME, c.claim.text)] = _not_evaluated_reason(c, {})
    return out


def _not_evaluated_reason(judged, diverged: dict[str, str]) -> str:
    """Why a claim got no verdict: each compared run that stopped, with the first line of
    its message; else the claim's evidence (a metric not measurable)."""
    c = judged.claim
    labels = dict.fromkeys([c.variant, c.other] + [x for pair in c.also for x in pair])
    stopped = [f"{label} stopped: {str(diverged[label]).splitlines()[0]}" for label in labels if label in diverged]
    return "; ".join(stopped) or judged.evidence


def sensitivity_settings() -> list[tuple[str, DesignSetting | None]]:
    """(label, setting) of each setting the study judges every claim with: the nominal
    procedure (None: the shipped controllers), then each derived constant x each of
    :data:`FACTORS`, then each fitted constant (:data:`FITTED`) x each of them."""
    return ([("nominal", None)]
            + [(f"{name} x{f:g}", DesignSetting(replace(DerivedFactors(), **{name: f})))
               for name in DerivedFactors.names() for f in FACTORS]
            + [(f"{name} x{f:g}", DesignSetting(**{name: f})) for name in FITTED for f in FACTORS])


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
    tasks = [(scenarios, label, setting, sweep) for label, setting in settings]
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
    scenarios, label, setting, sweep = task
    return label, claim_verdicts(scenarios, setting, sweep)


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
            return table.read_text() + "\n" + provenance_note(Path(folder), provenance) + "\n"
    return ("## Sensitivity of the verdicts to the derived constants\n\n"
            "No stored study found. `hybridauv sensitivity --out OUT/sensitivity` (about two and a half minutes on 2 cores) re-judges "
            "every claim with each derived constant of the gain procedure x0.5 and x2; a later `reproduce` into "
            "the same folder includes its table here.\n")


def provenance_note(folder: Path, provenance: dict, command: str = "hybridauv sensitivity",
                    rerun: str = "`hybridauv sensitivity --out OUT/sensitivity` (about two and a half minutes on 2 cores)") -> str:
    """One sentence: when ``command`` measured the stored study in ``folder``, on full or
    shortened runs, and whether on this version of the code and data (its ``fingerprint``)
    or an earlier one (then how to measure it again: ``rerun``)."""
    current = source_fingerprint()
    when = provenance.get("written", "an unknown date")
    span = ("full-length runs" if provenance.get("duration") is None
            else f"runs shortened to {provenance['duration']:g} s")
    if provenance.get("fingerprint") == current:
        version = f"on this version of the code and data (source fingerprint {current})"
    else:
        version = (f"on an **earlier version** of the code or data (source fingerprint "
                   f"{provenance.get('fingerprint')}, this version {current}): the verdicts above this section are "
                   f"this version's, the table may be out of date; {rerun} measures it again")
    return f"Measured by `{command}` on {when}, {span}, {version}. Table: `{folder}`."
