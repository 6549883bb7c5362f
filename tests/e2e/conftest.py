"""Every test in tests/e2e/ runs the pipeline, stage processes or a cluster: marked slow here,
by its folder, so ``python -m pytest -m "not slow"`` (or ``python -m pytest tests/unit``) skips
them while developing."""

from __future__ import annotations

from pathlib import Path

import pytest

E2E = Path(__file__).resolve().parent


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if E2E in Path(item.path).resolve().parents:
            item.add_marker(pytest.mark.slow)
