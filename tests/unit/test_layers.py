"""Layers import downward only (STYLE.md, habit 11): a new arrow upward fails here at once.

errors -> params and the other leaves -> io -> stereo -> network -> data -> fill / training
-> evaluation -> pipeline -> cli -> __main__ -> stages / tools (``LAYERS``, tests/helpers.py).
A module imports its own group and the groups of lower layers; siblings of one layer (fill
and training, stages and tools) never import each other.
Imports inside functions count too: a lazy import is still an arrow.
"""

from __future__ import annotations

import ast
from pathlib import Path

from tests.helpers import LAYERS, ROOT

PROJECT_PACKAGES = ("depthloop", "stages", "tools")


def group_of(module: str) -> tuple[int, str]:
    """(layer index, group) of a module: its longest matching group prefix (``depthloop``
    itself matches only its ``__init__``, so a new subpackage must be placed)."""
    matches = [
        (len(group), rank, group)
        for rank, layer in enumerate(LAYERS)
        for group in layer
        if module == group or (module.startswith(group + ".") and group != "depthloop")
    ]
    if not matches:
        raise LookupError(f"{module} is in no layer of LAYERS; add it where it belongs")
    _, rank, group = max(matches)
    return rank, group


def imported_modules(source: str) -> list[tuple[int, str]]:
    """(line, module) of every project import in ``source``, nested ones included."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        found += [(node.lineno, n) for n in names if n and n.split(".")[0] in PROJECT_PACKAGES]
    return found


def layer_violations(module: str, source: str) -> list[str]:
    """Every import of ``module`` (whose text is ``source``) against the layer order."""
    rank, group = group_of(module)
    errors = []
    for line, target in imported_modules(source):
        target_rank, target_group = group_of(target)
        if target_group == group or target_rank < rank:
            continue
        way = "a sibling" if target_rank == rank else "a higher layer"
        errors.append(f"{module}:{line} imports {target} ({way}: {target_group})")
    return errors


def project_modules() -> dict[str, Path]:
    """Module name -> file of every Python file of the library, the stages and the tools."""
    modules = {}
    for package in PROJECT_PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def test_every_module_sits_in_a_layer():
    for module in project_modules():
        group_of(module)  # raises, naming the module, when LAYERS does not place it


def test_every_import_points_down_the_layers():
    errors = [
        error
        for module, path in project_modules().items()
        for error in layer_violations(module, path.read_text())
    ]
    assert not errors, "imports against the layer order:\n" + "\n".join(errors)


def test_an_upward_or_sibling_import_is_caught():
    upward = "def f():\n    from depthloop.learned.guided import guided_fill\n"
    assert layer_violations("depthloop.fill.filler", upward) == [
        "depthloop.fill.filler:2 imports depthloop.learned.guided "
        "(a higher layer: depthloop.learned)"
    ]
    sibling = "from depthloop.training.trainer import TrainConfig\n"
    assert "a sibling" in layer_violations("depthloop.fill.filler", sibling)[0]
    assert layer_violations("tools.speed", "import stages.prepare\n")
    downward = "from depthloop.io.cityscapes import Camera\nfrom depthloop.fill import holes\n"
    assert layer_violations("depthloop.learned.guided", downward) == []
