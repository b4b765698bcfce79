"""A real library for the app's state tests: the bundled CMU sample (12 labelled clips, real core, real
files) copied next to one broken file, and a :class:`BrowserState` on it whose query engine counts its
runs (the real ``run_query`` underneath). The fixtures ``library`` and ``state`` (that library, and a
state on it) are shared through tests/conftest.py; a test module's own ``library`` fixture overrides it."""

from __future__ import annotations

from pathlib import Path

import pytest

from mocapsphere_core.sample import copy_sample

WALK = "walk_02_01.bvh.gz"  # entry 9 (entries are sorted by path); walks are entries 9, 10, 11
WALK_POSES = (18, 52, 88, 119)  # one gait cycle's four phases (what Suggest marks first on it)


def sample_library(folder: Path) -> Path:
    """The sample copied into ``folder`` plus ``bad.bvh`` (no MOTION section)."""
    lib = copy_sample(folder)
    (lib / "bad.bvh").write_text("HIERARCHY\n")
    return lib


def counted_state(library: Path, autosave: Path, *, open_it: bool = True):
    """A BrowserState on ``library`` with ``state.calls`` = {"query": runs, "last": the last Query}."""
    from app.state import BrowserState

    s = BrowserState(autosave_path=autosave, workers=1)
    calls: dict = {"query": 0}
    real = s.engine

    def engine(index, query, **kw):
        calls["query"] += 1
        calls["last"] = query
        return real(index, query, **kw)

    s.engine = engine
    s.calls = calls
    if open_it:
        s.open_library(library, wait=True)
    return s


def walk_query(state, poses=WALK_POSES) -> None:
    """Select the walk and mark ``poses`` as key poses."""
    assert state.select_path(WALK)
    for f in poses:
        state.mark_new_pose(f)


@pytest.fixture
def library(tmp_path):
    return sample_library(tmp_path / "lib")


@pytest.fixture
def state(library, tmp_path):
    return counted_state(library, tmp_path / "cache" / "autosave.json")
