"""Every public name's docstring has its sections, and its example runs as written.

The public API is ``depthloop._PUBLIC`` (the README's names are among them). A function's
docstring has ``Args:``, ``Returns:``, ``Raises:`` and ``Example:``; a class's an ``Example:``.
Each example is a doctest run here on its own, with nothing imported for it (each imports what
it uses), on tiny in-memory arrays or files in a temporary folder.
"""

from __future__ import annotations

import doctest
import inspect
import re

import pytest

import depthloop
from tests.helpers import ROOT

# names whose docstrings are not held here, with the reason
NOT_CHECKED: dict[str, str] = {}
FUNCTION_SECTIONS = ("Args:", "Returns:", "Raises:", "Example:")
CLASS_SECTIONS = ("Example:",)
OPTIONS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
CHECKED = sorted(set(depthloop._PUBLIC) - set(NOT_CHECKED))


def sections(docstring: str) -> set[str]:
    """The section headings of a Google-style docstring: lines that are one word and a colon."""
    return {line.strip() for line in docstring.splitlines() if re.fullmatch(r"\s*\w+:", line)}


def test_every_name_not_checked_is_public_and_the_readme_names_are() -> None:
    assert set(NOT_CHECKED) <= set(depthloop._PUBLIC)
    section = (ROOT / "README.md").read_text().split("## Python API", 1)[1]
    named = set(re.findall(r"depthloop\.(\w+)\(", section))
    assert named and named <= set(depthloop._PUBLIC), named - set(depthloop._PUBLIC)


@pytest.mark.parametrize("name", CHECKED)
def test_docstring_has_its_sections(name: str) -> None:
    obj = getattr(depthloop, name)
    docstring = inspect.getdoc(obj) or ""
    wanted = CLASS_SECTIONS if inspect.isclass(obj) else FUNCTION_SECTIONS
    missing = [heading for heading in wanted if heading not in sections(docstring)]
    assert not missing, f"depthloop.{name}'s docstring lacks {missing}"
    summary = docstring.splitlines()[0]
    assert summary.endswith("."), f"depthloop.{name}: a one-line summary first, {summary!r}"


@pytest.mark.parametrize("name", CHECKED)
def test_example_runs_as_written(name: str) -> None:
    obj = getattr(depthloop, name)
    finder = doctest.DocTestFinder(recurse=False)
    tests = [test for test in finder.find(obj, f"depthloop.{name}", globs={}) if test.examples]
    assert len(tests) == 1, f"depthloop.{name}'s docstring holds no >>> example"
    runner = doctest.DocTestRunner(optionflags=OPTIONS)
    report: list[str] = []
    result = runner.run(tests[0], out=report.append)
    assert result.failed == 0, "".join(report)
