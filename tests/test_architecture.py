"""The layout rule: a stage imports only from the stages before it (docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import hybridauv

#: The data-flow order of the stages (docs/architecture.md, "Data flow and folders").
STAGES = ("core", "vehicle", "actuators", "control", "allocation", "stack", "runtime", "simulation",
          "scenarios", "analysis", "sil", "studies", "cli")
PACKAGE = Path(hybridauv.__file__).parent


def _imported_stages(path: Path) -> set[str]:
    """Stages a module imports (relative imports resolved against its own stage)."""
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                parts = (node.module or "").split(".")
                if parts[0] == "hybridauv" and len(parts) > 1:
                    found.add(parts[1])
            elif node.level == 2 and node.module:
                found.add(node.module.split(".")[0])
            elif node.level == 2:
                found.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "hybridauv" and len(parts) > 1:
                    found.add(parts[1])
    return found


def test_every_stage_folder_is_in_the_order():
    folders = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert folders == set(STAGES)


def test_stages_import_only_from_earlier_stages():
    bad = []
    for stage in STAGES:
        allowed = set(STAGES[:STAGES.index(stage) + 1])
        for path in (PACKAGE / stage).rglob("*.py"):
            for other in _imported_stages(path) - allowed:
                if other in STAGES:
                    bad.append(f"{path.relative_to(PACKAGE)} imports {other}")
    assert not bad, bad


def test_the_checker_sees_a_back_edge(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from ..simulation.plant import build_plant\nimport hybridauv.cli.main\n")
    assert _imported_stages(f) == {"simulation", "cli"}
