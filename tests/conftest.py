"""Checks that hold for every test: each summary.json a test leaves behind parses with a
strict JSON parser (no NaN, no Infinity: issue 17)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

# A folder holding this file has files damaged on purpose (the broken-run tests).
BROKEN_ON_PURPOSE = "BROKEN_ON_PURPOSE"


def strict_json(path: Path):
    """Parse ``path`` refusing NaN and Infinity, as strict readers (JavaScript, jq) do."""

    def refuse(name: str):
        raise ValueError(f"{path}: non-standard JSON constant {name}")

    return json.loads(path.read_text(), parse_constant=refuse)


def _check_summaries(root: Path) -> None:
    for path in root.rglob("summary.json"):
        if (path.parent / BROKEN_ON_PURPOSE).exists():
            continue
        strict_json(path)


@pytest.fixture(autouse=True)
def _summaries_are_strict_json(request):
    yield
    tmp = request.node.funcargs.get("tmp_path")
    if tmp is not None:
        _check_summaries(tmp)


@pytest.fixture(scope="session", autouse=True)
def _all_summaries_are_strict_json(tmp_path_factory):
    """The same for folders made by module- and session-scoped fixtures."""
    yield
    _check_summaries(tmp_path_factory.getbasetemp())


@pytest.fixture
def millsim_cache(tmp_path_factory, monkeypatch):
    """Settled charges cached in the session's temporary folder, not the user's; no
    debug tracebacks (the CLI's one-line messages are what is tested)."""
    monkeypatch.setenv("MILLSIM_CACHE", str(tmp_path_factory.getbasetemp() / "millsim-cache"))
    monkeypatch.delenv("MILLSIM_DEBUG", raising=False)
