"""Shared pytest fixtures: the committed results fixture and one report built from it per session."""

import json
import os
import shutil

import pytest

from reports.build import build_report

FIXTURE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fixtures", "results")


@pytest.fixture(scope="session")
def fixture_dir():
    return FIXTURE


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """The report built from the full fixture: {"out": dir, "figures": {id: FigureInfo}, "result": ...}."""
    out = tmp_path_factory.mktemp("report")
    result = build_report(FIXTURE, str(out), log=lambda *a: None)
    with open(out / "figures.json") as f:
        on_disk = json.load(f)
    return {"out": out, "result": result, "figures": {f["id"]: f for f in on_disk["figures"]},
            "not_run": on_disk["not_run"]}


@pytest.fixture
def fixture_copy(tmp_path):
    """A writable copy of the fixture results folder."""
    dst = tmp_path / "results"
    shutil.copytree(FIXTURE, dst)
    return dst
