"""dvc.yaml lists, for every stage, each project module its entry module imports."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def project_imports(module: str, seen: set[str] | None = None) -> set[str]:
    """``stages/*.py`` files that ``stages.<module>`` imports, directly or not (itself included)."""
    seen = set() if seen is None else seen
    path = f"stages/{module}.py"
    if path in seen:
        return seen
    seen.add(path)
    for node in ast.walk(ast.parse((ROOT / path).read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("stages."):
            project_imports(node.module.split(".", 1)[1], seen)
    return seen


def test_every_stage_depends_on_the_modules_it_imports():
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name, stage in stages.items():
        stage = stage.get("do", stage)
        entry = stage["cmd"].split("python -m stages.", 1)[1].split()[0]
        missing = project_imports(entry) - set(stage["deps"])
        assert not missing, f"stage {name} imports {sorted(missing)} but does not list them in deps"
