"""Architecture rules (docs/ARCHITECTURE.md), checked on the source: data flows one way down the package order, only
the model, the trainer and the bundle export import torch, and the tower side needs nothing of the training side.

ORDER lists the tower's packages first (up to `recorded`), then the training side; a package imports only packages
before it. The tower side (TOWER_PACKAGES and TOWER_CLI) must import, directly or through anything it imports
(function-level imports included: a lazy import still runs when the command does), neither a training-side package
nor a module of the `train` extra, so `pip install towerkit` without extras runs bundles.
"""

from __future__ import annotations

import ast
from pathlib import Path

from towerkit.cli.extras import TRAIN_EXTRA_MODULES

PACKAGE = Path(__file__).resolve().parents[1] / "towerkit"
ORDER = ["errors", "files", "descriptors", "geo", "camera", "positioning", "track", "data", "detect", "bundle", "runtime",
         "recorded", "sim", "model", "train", "export", "evaluate", "workflows", "cli"]
TOWER_PACKAGES = tuple(ORDER[:ORDER.index("recorded") + 1])
TRAIN_PACKAGES = ("sim", "model", "train", "export", "evaluate", "workflows")
TORCH_ALLOWED = ("towerkit.model", "towerkit.train", "towerkit.export")
#: The CLI modules a tower runs (their commands need only the base install).
TOWER_CLI = ("towerkit.cli", "towerkit.cli.main", "towerkit.cli.errors", "towerkit.cli.extras", "towerkit.cli.airport",
             "towerkit.cli.camera", "towerkit.cli.detect", "towerkit.cli.bundle", "towerkit.cli.run",
             "towerkit.cli.options")


def _modules() -> dict[str, ast.Module]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        name = ".".join(("towerkit", *path.relative_to(PACKAGE).with_suffix("").parts)).removesuffix(".__init__")
        modules[name] = ast.parse(path.read_text(), str(path))
    return modules


MODULES = _modules()


def _is_package(name: str) -> bool:
    return (PACKAGE.joinpath(*name.split(".")[1:]) / "__init__.py").is_file()


def _imports(name: str, tree: ast.Module, top_level_only: bool = False) -> set[str]:
    """Every module `name` imports (absolute names; `from a import b` adds a.b when b is a module), anywhere in the
    file or, with `top_level_only`, only in statements that run on import (not inside functions)."""
    nodes = ast.walk(tree) if not top_level_only else _module_level(tree)
    names: set[str] = set()
    package = name if _is_package(name) else name.rpartition(".")[0]
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            names.add(module)
            names.update(f"{module}.{alias.name}" for alias in node.names if f"{module}.{alias.name}" in MODULES)
    return names


def _module_level(tree: ast.Module):
    """Nodes that run when the module is imported: everything outside function bodies."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(child for child in ast.iter_child_nodes(node)
                     if not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))


def _with_parents(module: str) -> list[str]:
    """Importing a.b.c runs a, a.b and a.b.c."""
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def _package(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "towerkit" else None


def _reach(roots: tuple[str, ...], top_level_only: frozenset[str] = frozenset()) -> dict[str, str]:
    """Everything the roots import, transitively: imported name -> the towerkit module that imports it. Modules in
    `top_level_only` count only with what they import on import (their commands are train-side)."""
    seen: dict[str, str] = {}
    todo = [m for root in roots for m in _with_parents(root)]
    done: set[str] = set()
    while todo:
        module = todo.pop()
        if module in done or module not in MODULES:
            continue
        done.add(module)
        for imported in _imports(module, MODULES[module], module in top_level_only):
            for name in _with_parents(imported):
                seen.setdefault(name, module)
                if name in MODULES:
                    todo.append(name)
    return seen


def test_every_package_is_in_the_package_order():
    packages = {_package(name) for name in MODULES} - {None}
    assert packages <= set(ORDER), f"unknown packages: {packages - set(ORDER)}"
    assert set(ORDER) == set(TOWER_PACKAGES) | set(TRAIN_PACKAGES) | {"cli"}


def test_packages_import_only_earlier_packages():
    violations = []
    for name, tree in MODULES.items():
        package = _package(name)
        if package is None:
            continue
        for imported in _imports(name, tree):
            target = _package(imported)
            if target and target in ORDER and ORDER.index(target) > ORDER.index(package):
                violations.append(f"{name} imports {imported}")
    assert not violations, violations


def test_only_model_train_and_export_import_torch():
    offenders = [
        name for name, tree in MODULES.items()
        if any(i == "torch" or i.startswith("torch.") for i in _imports(name, tree)) and not name.startswith(TORCH_ALLOWED)
    ]
    assert not offenders, offenders


def test_detect_imports_nothing_from_sim():
    """Detection (the tower side) must not need the simulator: the detector error model lives in detect/."""
    offenders = [
        f"{name} imports {imported}" for name, tree in MODULES.items() if _package(name) == "detect"
        for imported in _imports(name, tree) if _package(imported) == "sim"
    ]
    assert not offenders, offenders


def _train_side_hits(reached: dict[str, str]) -> list[str]:
    return sorted(
        f"{by} imports {name}" for name, by in reached.items()
        if _package(name) in TRAIN_PACKAGES or name.split(".")[0] in TRAIN_EXTRA_MODULES
    )


def test_tower_side_needs_nothing_of_the_training_side():
    """The tower packages and the tower's CLI modules, with everything they import (also inside functions), import
    no training-side package and no module of the `train` extra (torch, safetensors, matplotlib, openap, scipy)."""
    tower = tuple(name for name in MODULES if _package(name) in TOWER_PACKAGES) + TOWER_CLI
    train_cli = frozenset(name for name in MODULES if _package(name) == "cli" and name not in TOWER_CLI)
    hits = _train_side_hits(_reach(tower, top_level_only=train_cli))
    assert not hits, hits


def test_the_walk_sees_lazy_and_transitive_imports():
    """The walk itself: a training-side CLI module reaches torch through a function-level import of towerkit.train,
    and bundle building (towerkit.export) reaches torch through its lazy import of the ONNX export."""
    assert "torch" in _reach(("towerkit.cli.train",)), "function-level import of towerkit.train not followed"
    assert "torch" not in _reach(("towerkit.cli.train",), top_level_only=frozenset({"towerkit.cli.train"}))
    assert _reach(("towerkit.export.build",))["towerkit.export.graphs"] == "towerkit.export.build"
    assert "towerkit.train.checkpoint" in _reach(("towerkit.cli.bundle_build",))


SIM_ORDER = ["flight", "observation", "rendering"]


def test_sim_subpackages_import_only_downwards():
    """Inside the simulator: flight (what the aircraft does) <- observation (what cameras measure) <- rendering
    (images); every simulator module lives in one of them."""
    violations, loose = [], []
    for name, tree in MODULES.items():
        parts = name.split(".")
        if parts[:2] != ["towerkit", "sim"] or len(parts) == 2:
            continue
        if parts[2] not in SIM_ORDER:
            loose.append(name)
            continue
        for imported in _imports(name, tree):
            target = imported.split(".")
            if target[:2] == ["towerkit", "sim"] and len(target) > 2 and target[2] in SIM_ORDER \
                    and SIM_ORDER.index(target[2]) > SIM_ORDER.index(parts[2]):
                violations.append(f"{name} imports {imported}")
    assert not loose and not violations, (loose, violations)

