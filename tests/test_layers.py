"""Imports run one way: cli > stages > the execution layer > building blocks > config, with no
cycle anywhere and no import of a depthnav module written inside a function (outside the CLI,
which loads each stage when its command runs). Checked on the source tree itself, by reading it."""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

STAGE_ORDER = ("envs", "navigate", "deploy", "learn", "generate")
"""The stages, each allowed to import only those after it: the Gymnasium environments run
navigate's episodes, navigation loads exported model files (deploy), export reads checkpoints
(learn), the training benchmarks make data (generate)."""
CLI = ("depthnav.cli", "depthnav.cli_errors", "depthnav.launch")
BOTTOM = ("depthnav", "depthnav.config", "depthnav.errors")
"""config and the error classes it raises: imported by everything, importing nothing above."""


def modules(root: Path) -> dict[str, Path]:
    """Module name -> file of every module of the ``depthnav`` package under ``root``."""
    out = {}
    for path in sorted((root / "depthnav").rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _targets(node: ast.Import | ast.ImportFrom, module: str, known: dict[str, Path]) -> list[str]:
    """The depthnav modules an import statement in ``module`` loads."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in known]
    if node.level:
        package = module.split(".") if known[module].name == "__init__.py" else module.split(".")[:-1]
        base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else []))
    else:
        base = node.module or ""
    found = []
    for alias in node.names:
        if f"{base}.{alias.name}" in known:
            found.append(f"{base}.{alias.name}")
        elif base in known:
            found.append(base)
    return found


def import_graph(root: Path) -> tuple[dict[str, set[str]], list[str]]:
    """(module -> the depthnav modules it imports, the function-level imports of depthnav modules
    outside the CLI as 'module:line -> target')."""
    known = modules(root)
    graph: dict[str, set[str]] = {m: set() for m in known}
    inside: list[str] = []
    for module, path in known.items():
        tree = ast.parse(path.read_text(), str(path))
        top = set(id(n) for n in tree.body)
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            targets = [t for t in _targets(node, module, known) if t != module]
            graph[module].update(targets)
            guarded = any(node in ast.walk(b) for b in tree.body if isinstance(b, ast.If))  # TYPE_CHECKING blocks
            if targets and id(node) not in top and not guarded and module not in CLI:
                inside += [f"{module}:{node.lineno} -> {t}" for t in targets]
    return graph, inside


def layer(module: str) -> tuple[int, int]:
    """(layer, rank among the stages): higher may import lower, never the other way."""
    if module in CLI:
        return (4, 0)
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in STAGE_ORDER:
        return (3, len(STAGE_ORDER) - STAGE_ORDER.index(parts[1]))
    if len(parts) > 1 and parts[1] == "engines":
        return (2, 0)
    if module in BOTTOM or module.startswith("depthnav.config."):
        return (0, 0)
    return (1, 0)


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def violations(root: Path) -> list[str]:
    """Every upward import, every cycle and every function-level depthnav import, one line each."""
    graph, inside = import_graph(root)
    found = [f"import inside a function: {line}" for line in inside]
    for module, targets in sorted(graph.items()):
        for target in sorted(targets):
            if _package(module) != _package(target) and layer(target) > layer(module):
                found.append(f"upward import: {module} -> {target}")
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(module: str) -> None:
        state[module] = 1
        stack.append(module)
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                found.append("cycle: " + " -> ".join(stack[stack.index(target):] + [target]))
            elif target not in state:
                visit(target)
        stack.pop()
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module)
    return found


def test_imports_run_one_way():
    assert violations(SRC) == []


def _copy(tmp_path: Path) -> Path:
    root = tmp_path / "src"
    shutil.copytree(SRC / "depthnav", root / "depthnav", ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    return root


def test_the_check_fails_on_an_added_cycle(tmp_path):
    root = _copy(tmp_path)
    camera = root / "depthnav" / "camera.py"
    camera.write_text(camera.read_text() + "\nfrom depthnav.collision import checked_radius  # closes a cycle\n")
    found = violations(root)
    assert any(line.startswith("cycle: ") and "depthnav.camera" in line and "depthnav.collision" in line
               for line in found), found


def test_the_check_fails_on_an_upward_or_hidden_import(tmp_path):
    root = _copy(tmp_path)
    (root / "depthnav" / "config" / "late.py").write_text("from depthnav.navigate.local import PLANNERS\n")
    (root / "depthnav" / "stats.py").write_text((root / "depthnav" / "stats.py").read_text()
                                               + "\n\ndef _late():\n    from depthnav import scene\n")
    (root / "depthnav" / "generate" / "peek.py").write_text("from depthnav.learn import model\n")
    found = violations(root)
    assert "upward import: depthnav.config.late -> depthnav.navigate.local" in found, found
    assert "upward import: depthnav.generate.peek -> depthnav.learn.model" in found, found
    assert any(line.startswith("import inside a function: depthnav.stats:") for line in found), found


def test_the_layers_are_ordered():
    chain = ("depthnav.cli", "depthnav.envs.env", "depthnav.navigate.stage", "depthnav.deploy.export", "depthnav.learn.train",
             "depthnav.generate.stage", "depthnav.engines", "depthnav.rng", "depthnav.config")
    assert all(m in modules(SRC) for m in chain)
    assert [layer(m) for m in chain] == sorted((layer(m) for m in chain), reverse=True)
    assert len({layer(m) for m in chain}) == len(chain)


def test_modules_and_functions_stay_small():
    """No module over 400 lines and no function over 60 (the house limits)."""
    large = []
    for name, path in modules(SRC).items():
        text = path.read_text()
        if text.count("\n") > 400:
            large.append(f"{name}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 60:
                large.append(f"{name}.{node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert large == []
