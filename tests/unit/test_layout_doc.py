"""docs/layout.md says what the imports say: the same layers in the same order, every module."""

from __future__ import annotations

import re

from tests.helpers import LAYERS, ROOT

LAYOUT = ROOT / "docs" / "layout.md"


def documented_layers() -> list[tuple[str, ...]]:
    """The numbered layers of docs/layout.md: the code names on each line, lowest first."""
    section = LAYOUT.read_text().split("## The layers, lowest first", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in section.splitlines() if re.match(r"\d+\. ", line)]
    return [tuple(re.findall(r"`([\w.]+)`", line.split(":", 1)[0])) for line in lines]


def test_layout_lists_the_layers_of_the_layer_test_in_order():
    assert documented_layers() == [tuple(layer) for layer in LAYERS]


def test_layout_names_every_module_of_the_package():
    text = LAYOUT.read_text()
    modules = sorted((ROOT / "depthloop").rglob("*.py"))
    unnamed = [
        str(path.relative_to(ROOT))
        for path in modules
        if path.name != "__init__.py" or path.parent.name == "depthloop"
        if not re.search(rf"\b{re.escape(path.name)}\b", text)
    ]
    assert not unnamed, f"docs/layout.md does not name {unnamed}"
