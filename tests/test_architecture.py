"""The layout rule: a stage imports only from the stages before it (docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import hybridauv

#: The data-flow order of the stages (docs/architecture.md, "Data flow and folders").
STAGES = ("core", "vehicle", "actuators", "control", "allocation", "detection", "stack", "runtime", "simulation",
          "scenarios", "analysis", "sil", "studies", "cli")
PACKAGE = Path(hybridauv.__file__).parent


def _imported_stages(path: Path) -> set[str]:
    """Stages a module imports (relative imports of any depth resolved against its own package)."""
    tree = ast.parse(path.read_text())
    try:  # the module's package path inside hybridauv, e.g. ["control", "laws"]
        package = list(path.resolve().relative_to(PACKAGE.resolve()).parent.parts)
    except ValueError:  # a file outside the package: as if it sat one stage deep
        package = ["?"]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                parts = (node.module or "").split(".")
                if parts[0] == "hybridauv" and len(parts) > 1:
                    found.add(parts[1])
                continue
            base = package[:len(package) - (node.level - 1)] if node.level <= len(package) else []
            target = base + (node.module.split(".") if node.module else [])
            if target:
                found.add(target[0])
            else:  # "from ... import stage": the names are stages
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


def _module_name(path: Path, package: Path) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_modules(path: Path, package_dir: Path, modules: set[str]) -> set[str]:
    """Package modules ``path`` imports, at module level or inside a function (a
    ``from X import name`` counts as importing X.name when that is a module, else X)."""
    here = _module_name(path, package_dir)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        else:
            continue
        found.update(t for t in targets if t in modules and t != here)
    return found


def _import_graph(package: Path) -> dict[str, set[str]]:
    paths = list(package.rglob("*.py"))
    modules = {_module_name(p, package) for p in paths}
    return {_module_name(p, package): _imported_modules(p, package, modules) for p in paths}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_package_has_no_import_circle():
    """No module reaches itself through imports, module-level or function-level ones."""
    circles = _circles(_import_graph(PACKAGE))
    assert not circles, circles


def test_the_circle_finder_sees_a_function_level_circle(tmp_path):
    pkg = tmp_path / "hybridauv" / "stage"
    pkg.mkdir(parents=True)
    (tmp_path / "hybridauv" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import f\n")
    (pkg / "b.py").write_text("def f():\n    from . import c\n")
    (pkg / "c.py").write_text("import hybridauv.stage.a\n")
    (pkg / "d.py").write_text("from .a import f\n")
    assert _circles(_import_graph(tmp_path / "hybridauv")) == [
        ["hybridauv.stage.a", "hybridauv.stage.b", "hybridauv.stage.c"]]


def test_the_checker_resolves_deep_relative_imports():
    # control/laws/msc.py: "..config" is control's, "...core" the package's core stage.
    f = PACKAGE / "control" / "laws" / "msc.py"
    assert _imported_stages(f) == {"core", "control"}


#: Literal 12s that are not the measurement / pose-velocity size (file, the line's text).
NOT_THE_STATE_SIZE = {
    ("actuators/models.py", "N_PAR = 12"),  # a surface's effectiveness coefficients
    ("studies/perturbation.py", "if len(idx) > 12:  # 4096 corners: check the members one at a time instead"),
    ("studies/sweep.py", "fig = Figure(figsize=(12, 8))"),  # inches
    ("vehicle/coefficients.py", "Z_ONE = 12  # z[12] = 1 (pads short monomials)"),  # a table variable's index
    ("vehicle/coefficients.py", "c = np.zeros(12)"),  # the 12 coefficients of a control table row
}


def test_no_literal_state_size_outside_core_state():
    """The measurement and [eta, nu] size is named once (core/state.py: N_MEAS, N_POSE_VELOCITY)."""
    import io
    import tokenize

    found = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel == "core/state.py":
            continue
        text = path.read_text()
        lines = text.splitlines()
        for tok in tokenize.generate_tokens(io.StringIO(text).readline):
            if tok.type == tokenize.NUMBER and tok.string == "12":
                line = lines[tok.start[0] - 1].strip()
                if (rel, line) not in NOT_THE_STATE_SIZE:
                    found.append(f"{rel}:{tok.start[0]}: {line}")
    assert not found, found
