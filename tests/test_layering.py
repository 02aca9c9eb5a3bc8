"""Architecture rules (DESIGN.md section 8), checked on the source: data flows one way down the pipeline, and only
the model, the trainer and the ONNX export import torch."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "towerkit"
ORDER = ["errors", "files", "descriptors", "geo", "camera", "positioning", "track", "data", "detect", "sim", "model", "train", "evaluate", "bundle", "runtime", "pipeline", "cli"]
TORCH_ALLOWED = ("towerkit.model", "towerkit.train", "towerkit.bundle.export")


def _modules() -> dict[str, ast.Module]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        name = ".".join(("towerkit", *path.relative_to(PACKAGE).with_suffix("").parts)).removesuffix(".__init__")
        modules[name] = ast.parse(path.read_text(), str(path))
    return modules


def _imports(tree: ast.Module) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "towerkit" else None


def test_every_package_is_in_the_pipeline_order():
    stages = {_stage(name) for name in _modules()} - {None}
    assert stages <= set(ORDER), f"unknown stage packages: {stages - set(ORDER)}"


def test_packages_import_only_earlier_stages():
    violations = []
    for name, tree in _modules().items():
        stage = _stage(name)
        if stage is None:
            continue
        for imported in _imports(tree):
            target = _stage(imported)
            if target and target in ORDER and ORDER.index(target) > ORDER.index(stage):
                violations.append(f"{name} imports {imported}")
    assert not violations, violations


def test_only_model_train_and_export_import_torch():
    offenders = [
        name for name, tree in _modules().items()
        if any(i == "torch" or i.startswith("torch.") for i in _imports(tree)) and not name.startswith(TORCH_ALLOWED)
    ]
    assert not offenders, offenders


def test_detect_imports_nothing_from_sim():
    """Detection (the tower side) must not need the simulator: the detector error model lives in detect/."""
    offenders = [
        f"{name} imports {imported}" for name, tree in _modules().items() if _stage(name) == "detect"
        for imported in _imports(tree) if _stage(imported) == "sim"
    ]
    assert not offenders, offenders
