"""Verdicts on the paper's claims: what one measured comparison says, and what it cannot.

Each claim on each reading of the paper gets one of three verdicts (issue 19):

* ``confirmed``: the measured numbers differ in the claimed direction by more than the
  tolerance;
* ``contradicted``: they differ the other way by more than the tolerance;
* ``indistinguishable``: they differ by less than the tolerance (no evidence either way).

The tolerance of a comparison between two runs is the larger of :data:`RELATIVE_TOLERANCE`
of the larger value and an absolute floor per quantity (:func:`absolute_floor`), about what
a sensor resolves: 1 cm, 1 cm/s, 0.5 deg, one control period. A "within 5 %" alone would
let a claim be decided by 0.21 mm/s (issue 19, Fig. 7(b)). A threshold claim (``value``)
has its threshold as its tolerance: only RELATIVE_TOLERANCE of the threshold applies
(:func:`compare_threshold`), and one that could not fail on its data (a value of exactly 0,
or 10x inside the threshold) is flagged "no margin to fail" (:func:`no_margin`).

Two more outcomes are not verdicts on the paper:

* ``not testable here``: the compared variants fly the same law in the claim's DOF, with
  the same switching and start (:func:`identical_law_reason`): here the MSC's and the
  S-plane's surge is one law (eq. 17), so a speed claim between them measures only the
  coupling with the other DOFs, not the laws it names;
* ``not evaluated``: a run is missing or a metric is not measurable.

A claim with several comparisons (``also`` pairs, one per speed in the sweep) is confirmed
when every comparison is, contradicted when any is (one counter-example refutes "at every
speed"), and indistinguishable otherwise.
"""

from __future__ import annotations

import math

__all__ = ["CONFIRMED", "CONTRADICTED", "INDISTINGUISHABLE", "NOT_TESTABLE", "NOT_EVALUATED", "VERDICTS",
           "PAPER_VERDICTS", "RELATIVE_TOLERANCE", "RELATION_SYMBOLS", "UNIT_FLOORS", "LAW_SECTIONS", "absolute_floor", "compare",
           "compare_threshold", "NO_MARGIN_RATIO", "no_margin", "combine", "tally", "HOLDS", "FAILS", "DEPENDS", "robustness_label", "label_kind", "identical_law_reason", "verdict_counts"]

CONFIRMED = "confirmed"
CONTRADICTED = "contradicted"
INDISTINGUISHABLE = "indistinguishable"
NOT_TESTABLE = "not testable here"
NOT_EVALUATED = "not evaluated"
#: Every verdict a claim can get, in the order the report lists them.
VERDICTS = (CONFIRMED, CONTRADICTED, INDISTINGUISHABLE, NOT_TESTABLE, NOT_EVALUATED)
#: The three verdicts on a claim that was measured.
PAPER_VERDICTS = (CONFIRMED, CONTRADICTED, INDISTINGUISHABLE)

#: Relative difference below which two runs' metrics are not told apart (model and metric
#: uncertainty are larger than that; a 0.02 % "win" is no evidence either way).
RELATIVE_TOLERANCE = 0.05

#: Absolute floor of a difference, per unit of the metric: about a sensor's resolution
#: (depth gauge ~1 cm, DVL ~1 cm/s, compass ~0.5 deg), one control period (0.5 s) for a
#: time, 1 % for a fraction (overshoot, amplitude ratio), one reversal, 1 % of an
#: actuator's range of command travel, 100 J of actuator energy (~0.03 Wh).
UNIT_FLOORS = {"m": 0.01, "m/s": 0.01, "rad": math.radians(0.5), "s": 0.5, "1": 0.01, "count": 1.0,
               "ranges": 0.01, "J": 100.0}

#: The controller sections that serve each reference DOF (depth: heave and the pitch that
#: eq. 1's guidance commands; a run's energy: all of them).
LAW_SECTIONS = {"speed": ("surge",), "heading": ("yaw",), "depth": ("heave", "pitch"),
                "all": ("surge", "heave", "pitch", "yaw")}
#: Sections every law shares that also shape a DOF's response.
_SHARED_SECTIONS = ("switching", "guidance", "allocation")
#: Variant overrides that make two runs of the same law different experiments.
_VARIANT_SETTINGS = ("start", "switching_mode", "switching_speed", "fault_tolerant")


def absolute_floor(metric_unit: str, base_unit: str, window: float | None = None) -> float:
    """The floor of a difference of a metric in ``metric_unit`` (e.g. "m s" for a depth IAE).

    An integral (``base_unit`` times s, the IAE) gets the base floor held over its ``window``
    (s): two IAEs within it differ by less than the floor on average. A unit not listed gets
    no floor (0: the relative tolerance alone decides).
    """
    if metric_unit in UNIT_FLOORS:
        return UNIT_FLOORS[metric_unit]
    if metric_unit == f"{base_unit} s" and base_unit in UNIT_FLOORS and window is not None:
        return UNIT_FLOORS[base_unit] * max(window, 0.0)
    return 0.0


#: relation -> (the claimed sign of value - other, whether a tie confirms the claim)
_RELATIONS = {"less": (-1, False), "greater": (1, False), "at_most": (-1, True), "at_least": (1, True)}
RELATION_SYMBOLS = {"less": "<", "greater": ">", "at_most": "≤", "at_least": "≥"}


def compare(value: float, other: float, relation: str, floor: float) -> str:
    """The verdict of "``value`` is ``relation`` ``other``" (less / greater: strictly, by
    more than the tolerance; at_most / at_least: no worse than, within it). The tolerance
    is max(floor, RELATIVE_TOLERANCE x the larger magnitude). A strict claim within the
    tolerance is indistinguishable; an at_most / at_least one is confirmed there ("the MSC
    holds its performance": not measurably worse)."""
    sign, tie_confirms = _RELATIONS[relation]
    tolerance = max(floor, RELATIVE_TOLERANCE * max(abs(value), abs(other)))
    diff = value - other
    if abs(diff) <= tolerance:
        return CONFIRMED if tie_confirms else INDISTINGUISHABLE
    return CONFIRMED if diff * sign > 0 else CONTRADICTED


def compare_threshold(value: float, threshold: float, relation: str) -> str:
    """The verdict of "``value`` is ``relation`` the claim's ``threshold``": the threshold
    is the claim's own tolerance (often itself sensor-level: "below 1 cm/s"), so only a
    value within RELATIVE_TOLERANCE of it is indistinguishable (no absolute floor: a
    0.2 mm/s oscillation is below 1 cm/s, whatever a sensor resolves)."""
    return compare(value, threshold, relation, 0.0)


#: A confirmed threshold claim whose value is this far inside its threshold (or exactly at
#: zero) has no margin to fail on its data: flagged (issue 19: Fig. 5(b) passed 126x).
NO_MARGIN_RATIO = 10.0


def no_margin(value: float, threshold: float, relation: str) -> bool:
    """True when a threshold claim could not fail on this data: a value exactly 0 (a hold
    that never moved) or :data:`NO_MARGIN_RATIO` times inside the threshold."""
    sign = _RELATIONS[relation][0]
    if value == 0.0:
        return True
    if sign < 0:
        return threshold > 0 and value > 0 and threshold / value >= NO_MARGIN_RATIO
    return threshold > 0 and value / threshold >= NO_MARGIN_RATIO


def combine(verdicts: list[str]) -> str:
    """One verdict from the comparisons of a claim (module doc)."""
    if not verdicts:
        return NOT_EVALUATED
    if CONTRADICTED in verdicts:
        return CONTRADICTED
    if NOT_EVALUATED in verdicts:
        return NOT_EVALUATED
    return CONFIRMED if all(v == CONFIRMED for v in verdicts) else INDISTINGUISHABLE


def tally(verdicts: list[str]) -> str:
    """"2 confirmed, 1 contradicted of 3": how a claim of several comparisons was decided."""
    parts = [f"{verdicts.count(v)} {v}" for v in VERDICTS if v in verdicts]
    return f"{', '.join(parts)} of {len(verdicts)}"


def _settings(variant) -> tuple:
    return tuple(getattr(variant, k, None) for k in _VARIANT_SETTINGS)


def _same(cfg_a, cfg_b, sections) -> bool:
    for name in sections:
        a, b = getattr(cfg_a, name, None), getattr(cfg_b, name, None)
        if a is None or b is None or type(a) is not type(b) or a.model_dump() != b.model_dump():
            return False
    timing = ("control_period", "reference_speed", "feedback_units", "force_units_speed")
    return all(getattr(cfg_a.controller, k) == getattr(cfg_b.controller, k) for k in timing)


def identical_law_reason(claim, variants: dict, configs: dict) -> str | None:
    """Why ``claim`` cannot test the laws it compares, or None if it can.

    ``variants``: label -> the scenario's Variant; ``configs``: label -> the controller that
    ran. A claim is not testable when every pair it compares is two different variants whose
    controllers have identical sections for the claim's DOF (:data:`LAW_SECTIONS`, same law
    type and constants), identical switching, guidance and allocation, and the same start
    and overrides: the claim then names a difference between laws that is not there.
    """
    pairs = [(claim.variant, claim.other)] + list(claim.also)
    sections = LAW_SECTIONS[claim.dof]
    for a, b in pairs:
        if b is None or a == b or a not in configs or b not in configs:
            return None
        if configs[a] is None or configs[b] is None:
            return None
        if _settings(variants.get(a)) != _settings(variants.get(b)):
            return None
        if not _same(configs[a], configs[b], sections + _SHARED_SECTIONS):
            return None
    names = " and ".join(f"{a}/{b}" for a, b in pairs)
    return (f"{names} fly one and the same {' and '.join(sections)} law (identical sections, switching and start): "
            f"a {claim.dof} difference between them comes only from the coupling with the other DOFs' laws")


def verdict_counts(verdicts) -> str:
    """"3 confirmed, 2 contradicted": the verdicts of a list, in :data:`VERDICTS` order."""
    verdicts = list(verdicts)
    known = [v for v in VERDICTS if v in verdicts]
    other = sorted(set(verdicts) - set(VERDICTS))
    return ", ".join(f"{verdicts.count(v)} {v}" for v in known + other)


HOLDS = "holds under every reading"
FAILS = "fails under every reading"
DEPENDS = "depends on"


#: How many unevaluated readings a label names one by one (the rest are counted).
_NAMED_UNEVALUATED = 3


def robustness_label(nominal: str, others: list[tuple], noun: str = "readings") -> str:
    """One label for a claim over the readings of the paper (hybridauv.studies.readings):
    ``nominal`` its verdict on the nominal reading, ``others`` (axis, verdict) or (axis,
    verdict, why, reading name) per other reading. ``holds under every reading``: confirmed under
    each reading that judged it; ``fails under every reading``: confirmed under none of
    them (contradicted or indistinguishable, the verdict per reading says which);
    ``depends on AXIS, ...``: confirmed under some, naming the axes whose value flips it;
    ``not testable here`` / ``not evaluated``: the nominal verdict.

    A reading under which the claim got no verdict on the paper (``not evaluated``: a run
    diverged, a metric is not measurable, a setting's task failed; or ``not testable here``)
    flips nothing: the label counts it apart, "...; not evaluated under 2 of 25 readings:
    pitch_rate x0.5 (splane stopped: ...), ...", with each one's reason (:func:`label_kind`
    gives the label without it; ``noun``: what the others are, "readings" or "settings")."""
    if nominal in (NOT_TESTABLE, NOT_EVALUATED):
        return nominal
    held = nominal == CONFIRMED
    judged = [o for o in others if o[1] in PAPER_VERDICTS]
    flips = sorted({o[0] for o in judged if (o[1] == CONFIRMED) != held})
    label = (HOLDS if held else FAILS) if not flips else f"{DEPENDS} " + ", ".join(flips)
    unjudged = [o for o in others if o[1] not in PAPER_VERDICTS]
    if not unjudged:
        return label
    named = []
    for o in unjudged[:_NAMED_UNEVALUATED]:
        name = o[3] if len(o) > 3 and o[3] else o[0]
        why = o[2] if len(o) > 2 and o[2] else o[1]
        named.append(f"{name} ({why})")
    more = len(unjudged) - len(named)
    return (f"{label}{_UNEVALUATED_SEPARATOR}not evaluated under {len(unjudged)} of {len(others)} {noun}: "
            f"{', '.join(named)}{f', and {more} more' if more else ''}")


_UNEVALUATED_SEPARATOR = "; "


def label_kind(label: str) -> str:
    """A robustness label without its note on the readings that could not evaluate the
    claim (what the report counts)."""
    return label.split(_UNEVALUATED_SEPARATOR, 1)[0]
