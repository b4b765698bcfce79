"""Shared fixtures: where the real data lives (read in place, never copied), and a per-test
index cache so no test writes to ~/.cache.

Fixtures: ``shared_data`` (``../shared/data``), ``cmu_dir``, ``bandai_dir`` (each skips with a clear
reason when missing), ``cmu_files`` / ``bandai_files`` (sorted BVH paths), ``bandai1`` / ``bandai2``
(an index of the set built once per session in a temporary folder, and its ``content`` labels),
``tmp_cache``.

Under CI (the ``CI`` environment variable set, as ``CI=true bash .ci/run`` and CI services do) a missing
``../shared/data`` stops the session with an error instead of skipping: a clone without the data
beside it skipped 80 tests and still passed.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"

# Test helpers such as tests/synthetic.py import as top-level modules from any working directory.
sys.path.insert(0, str(Path(__file__).resolve().parent))

from app_library import library, state  # noqa: E402,F401  (the app tests' real library and state)


def pytest_sessionstart(session):
    if os.environ.get("CI") and not SHARED_DATA.is_dir():
        raise pytest.UsageError(f"CI is set but the shared data is not at {SHARED_DATA}: CI runs from a clone "
                                f"with ../shared beside it (the real-data tests would only skip)")


def _need(path: Path) -> Path:
    if not path.is_dir():
        pytest.skip(f"real data not found at {path} (tests read ../shared/data in place)")
    return path


@pytest.fixture(autouse=True)
def tmp_cache(tmp_path_factory, monkeypatch) -> Path:
    """``MOCAPSPHERE_CACHE`` pointed at a fresh folder for every test: default index folders go there."""
    folder = tmp_path_factory.mktemp("cache")
    monkeypatch.setenv("MOCAPSPHERE_CACHE", str(folder))
    monkeypatch.setenv("MOCAPSPHERE_OUTPUT", str(folder / "output"))  # the browser's screenshots, exports
    monkeypatch.setenv("MOCAPSPHERE_DIALOGS", "typed")  # never a desktop dialog in a test
    return folder


@pytest.fixture(scope="session")
def shared_data() -> Path:
    return _need(SHARED_DATA)


@pytest.fixture(scope="session")
def cmu_dir(shared_data) -> Path:
    return _need(shared_data / "cmu")


@pytest.fixture(scope="session")
def bandai_dir(shared_data) -> Path:
    return _need(shared_data / "bandai1")


def _bvh_files(dataset: Path) -> list[Path]:
    files = sorted((dataset / "bvh").glob("*.bvh"))
    if not files:
        pytest.skip(f"no BVH files in {dataset / 'bvh'}")
    return files


@pytest.fixture(scope="session")
def cmu_files(cmu_dir) -> list[Path]:
    return _bvh_files(cmu_dir)


@pytest.fixture(scope="session")
def bandai_files(bandai_dir) -> list[Path]:
    return _bvh_files(bandai_dir)


def _indexed(shared_data, tmp_path_factory, name, column="content"):
    from mocapsphere_core.evaluate import read_labels
    from mocapsphere_core.index import build_index

    folder = _need(shared_data / name)
    index = build_index(folder, tmp_path_factory.mktemp(f"{name}-index"), workers=1)
    return index, read_labels(folder / "labels.csv", column)


@pytest.fixture(scope="session")
def cmu(shared_data, tmp_path_factory):
    """``(index, labels)``: ``cmu`` indexed once into a temporary folder, ``activity`` labels."""
    return _indexed(shared_data, tmp_path_factory, "cmu", "activity")


@pytest.fixture(scope="session")
def bandai1(shared_data, tmp_path_factory):
    """``(index, labels)``: ``bandai1`` indexed once into a temporary folder, ``content`` labels."""
    return _indexed(shared_data, tmp_path_factory, "bandai1")


@pytest.fixture(scope="session")
def bandai2(shared_data, tmp_path_factory):
    """``(index, labels)``: ``bandai2`` indexed once into a temporary folder, ``content`` labels."""
    return _indexed(shared_data, tmp_path_factory, "bandai2")
