"""CHANGELOG.md keeps the Keep a Changelog form and its top release is the installed version."""

from __future__ import annotations

import datetime
import importlib.metadata
import re

from tests.helpers import ROOT

CHANGELOG = ROOT / "CHANGELOG.md"
UNRELEASED = "## [Unreleased]"
# a release heading: ## [MAJOR.MINOR.PATCH] - YYYY-MM-DD
RELEASE = re.compile(r"^## \[(\d+)\.(\d+)\.(\d+)\] - (\d{4}-\d{2}-\d{2})$")


def headings() -> list[str]:
    """Every second-level heading of CHANGELOG.md, in file order."""
    return [line for line in CHANGELOG.read_text().splitlines() if line.startswith("## ")]


def releases() -> list[tuple[tuple[int, int, int], datetime.date]]:
    """(version, date) of every release heading, top first."""
    found = []
    for line in headings():
        match = RELEASE.match(line)
        if match:
            version = (int(match[1]), int(match[2]), int(match[3]))
            found.append((version, datetime.date.fromisoformat(match[4])))
    return found


def test_every_heading_is_unreleased_or_a_dated_release():
    wrong = [line for line in headings() if line != UNRELEASED and not RELEASE.match(line)]
    assert not wrong, (
        f"{CHANGELOG}: headings not of the form '## [x.y.z] - YYYY-MM-DD' "
        f"(or '{UNRELEASED}'): {wrong}"
    )


def test_unreleased_comes_first():
    assert headings()[0] == UNRELEASED, f"{CHANGELOG}: the first section must be {UNRELEASED}"


def test_versions_and_dates_descend():
    found = releases()
    assert found, f"{CHANGELOG}: no release heading"
    versions = [version for version, _ in found]
    dates = [date for _, date in found]
    assert versions == sorted(versions, reverse=True), f"versions not descending: {versions}"
    assert len(set(versions)) == len(versions), f"a version appears twice: {versions}"
    assert dates == sorted(dates, reverse=True), "a release is dated after the one above it"


def test_top_release_is_the_installed_version():
    top = ".".join(str(part) for part in releases()[0][0])
    installed = importlib.metadata.version("depthloop")
    assert top == installed, (
        f"{CHANGELOG}: top release {top}, installed depthloop {installed}; set the version in "
        "pyproject.toml and rerun `pip install -e . --no-deps`"
    )
