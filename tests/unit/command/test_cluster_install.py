"""Without Dask distributed, --cluster says the one command that installs it."""

from __future__ import annotations

import sys

import pytest

from depthloop.command.cluster import connect
from depthloop.errors import DepthloopError
from tests.helpers import ROOT


def test_without_dask_the_message_gives_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(DepthloopError) as error:
        connect("tcp://127.0.0.1:8786")
    message = str(error.value)
    assert message.startswith("--cluster needs Dask distributed")
    assert "pip install -e .[cluster]" in message


def test_the_readme_gives_the_same_command():
    assert "pip install -e .[cluster]" in (ROOT / "README.md").read_text()
