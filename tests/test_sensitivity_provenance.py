"""The stored sensitivity study: its source fingerprint, and the report's note on whether it
is current; the shipped table covers every claim the reproduction judges."""

from __future__ import annotations

import csv
import json
import os

from hybridauv.core.provenance import source_fingerprint
from hybridauv.scenarios.schema import builtin_scenarios, load_scenario
from hybridauv.studies.sensitivity import (SHIPPED, SensitivityRow, stored_sensitivity_section,
                                           write_sensitivity)


def _tree(root):
    (root / "vehicle").mkdir(parents=True)
    (root / "studies" / "data" / "sensitivity").mkdir(parents=True)
    (root / "studies" / "data" / "robustness").mkdir(parents=True)
    (root / "vehicle" / "model.py").write_text("MASS = 1.0\n")
    (root / "vehicle" / "oid1.toml").write_text("mass = 1.0\n")
    (root / "studies" / "data" / "readings.toml").write_text("[[axis]]\n")
    (root / "studies" / "data" / "sensitivity" / "table.md").write_text("stored result\n")
    (root / "studies" / "data" / "sensitivity" / "meta.csv").write_text("a,b\n")
    (root / "studies" / "data" / "robustness" / "robustness.csv").write_text("a,b\n")
    return root


def test_fingerprint_follows_content_not_file_times(tmp_path):
    root = _tree(tmp_path / "pkg")
    first = source_fingerprint(root)
    assert first == source_fingerprint(root) and len(first) == 16
    os.utime(root / "vehicle" / "model.py", (1, 1))  # a touch is not a change
    assert source_fingerprint(root) == first
    (root / "studies" / "data" / "sensitivity" / "meta.csv").write_text("a,b\n1,2\n")  # stored results do not count
    (root / "studies" / "data" / "robustness" / "robustness.csv").write_text("a,b\n1,2\n")
    assert source_fingerprint(root) == first
    (root / "studies" / "data" / "readings.toml").write_text("[[axis]]\nname = 'x'\n")  # the readings decide results
    assert source_fingerprint(root) != first
    (root / "studies" / "data" / "readings.toml").write_text("[[axis]]\n")
    assert source_fingerprint(root) == first
    (root / "vehicle" / "oid1.toml").write_text("mass = 1.5\n")  # data do
    changed = source_fingerprint(root)
    assert changed != first
    (root / "vehicle" / "oid1.toml").write_text("mass = 1.0\n")
    (root / "vehicle" / "model.py").write_text("MASS = 2.0\n")  # and code does
    assert source_fingerprint(root) not in (first, changed)


def test_report_says_whether_the_stored_study_is_current(tmp_path):
    rows = [SensitivityRow("fig7_depth_sine", "the MSC tracks better", "confirmed",
                           {"integral_time x2": "not confirmed", "integral_time x0.5": "confirmed"})]
    write_sensitivity(tmp_path / "own", rows, duration=60.0)
    text = stored_sensitivity_section(tmp_path / "own", SHIPPED)
    assert "integral_time x2: not confirmed" in text
    assert "on this version of the code and data" in text and "shortened to 60 s" in text
    meta = tmp_path / "own" / "sensitivity.json"
    stale = json.loads(meta.read_text()) | {"fingerprint": "0" * 16}
    meta.write_text(json.dumps(stale))
    text = stored_sensitivity_section(tmp_path / "own", SHIPPED)
    assert "earlier version" in text and "0" * 16 in text and source_fingerprint() in text
    assert "No stored study" in stored_sensitivity_section(tmp_path / "none", tmp_path / "neither")


def test_shipped_study_covers_every_claim_of_the_figure_experiments():
    with open(SHIPPED / "sensitivity.csv") as fh:
        judged = {(r["scenario"], r["claim"]) for r in csv.DictReader(fh) if r["variation"] == "nominal"}
    provenance = json.loads((SHIPPED / "sensitivity.json").read_text())
    assert provenance["duration"] is None  # full-length runs
    from hybridauv.analysis.report import claims_for_variants

    for name in builtin_scenarios():
        if not name.startswith("fig"):
            continue
        sc = load_scenario(name)
        for claim in claims_for_variants(sc, {v.label for v in sc.variants}):
            assert (name, claim.text.replace('"', "'")) in judged, (name, claim.text)
