"""The Ray engine on a local 2-CPU Ray cluster: the CMU sample indexed into 4 shards by Ray tasks,
both methods queried through one actor per shard, re-thresholds, all byte-identical to one process;
actors killed mid-query; a damaged shard named."""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path

import pytest
from same_results import assert_same_results

try:
    import ray
except ImportError:  # skipped with the reason, only when Ray itself is missing
    pytest.skip("Ray is not installed (pip install 'mocapsphere[ray]')", allow_module_level=True)

from mocapsphere_core.cli import main
from mocapsphere_core.distributed.ray_engine import RayCluster, RayLibrary
from mocapsphere_core.distributed.shards import load_catalogue, load_sharded
from mocapsphere_core.errors import MocapError
from mocapsphere_core.index import build_index
from mocapsphere_core.methods import DEFAULT_METHOD, METHODS
from mocapsphere_core.query import load_query, run_query

REPO = Path(__file__).resolve().parents[1]
QUERIES = sorted((REPO / "examples" / "cmu").glob("*.json"))
pytestmark = pytest.mark.ray
SHARD_FRAMES = 26000  # the CMU sample's 96,412 frames in 4 shards


@pytest.fixture(scope="module")
def cluster():
    """One local Ray cluster for the module (2 CPUs: this machine's), always shut down."""
    if ray.is_initialized():
        pytest.skip("a Ray session is already running in this process")
    with RayCluster(num_cpus=2) as c:
        yield c
    assert not ray.is_initialized()


@pytest.fixture(scope="module")
def indexes(cmu_dir, tmp_path_factory, request):
    """``(single-process index, sharded index folder)`` of the CMU sample; the sharded one built
    through the CLI with ``--engine ray`` (Ray tasks read the files). The single-process index is
    built first: its worker processes fork, which a process holding Ray's threads should not."""
    root = tmp_path_factory.mktemp("ray_indexes")
    single = build_index(cmu_dir, root / "single", workers=2)
    request.getfixturevalue("cluster")
    assert main(["index", str(cmu_dir), "--engine", "ray", "--shard-frames", str(SHARD_FRAMES),
                 "--out", str(root / "sharded"), "--quiet"]) == 0
    return single, root / "sharded"


def _queries():
    """Every example query under every registered method (the paper's and the default included)."""
    for path in QUERIES:
        for method in sorted(METHODS):
            q = load_query(path)
            q.method = method
            yield q


def test_ray_index_is_four_shards_equal_to_one_process(indexes):
    single, sharded = indexes
    catalogue = load_catalogue(sharded)
    assert len(catalogue.shards) == 4 and catalogue.total_frames == single.total_frames
    together = load_sharded(sharded)
    assert [e.path for e in together.entries] == [e.path for e in single.entries]
    assert [(e.frames, e.sha1, e.first_frame) for e in together.entries] == \
        [(e.frames, e.sha1, e.first_frame) for e in single.entries]
    assert (together.features == single.features).all()


def test_both_methods_and_rethresholds_identical_to_float_rounding(indexes):
    single, sharded = indexes
    compared = 0
    with RayLibrary(sharded) as library:
        for q in _queries():
            local = run_query(single, q)
            remote = library.query(q)
            for scale in (None, 0.5, 0.8, 1.25, 2.0):  # None: the query's own delta / radii
                delta = None if scale is None else scale * local.delta
                want = local.to_json(delta)
                assert_same_results(remote.to_json(delta), want, where=f"{q.clip} {q.method} {scale}")
                compared += bool(want["results"])
    assert compared >= 20  # most comparisons have results, not empty lists


def test_cli_query_engine_ray_matches_single_process(indexes, capsys):
    single, sharded = indexes
    for path in QUERIES:
        capsys.readouterr()
        assert main(["query", str(single.path), str(path), "--json"]) == 0
        want = capsys.readouterr().out
        assert main(["query", str(sharded), str(path), "--json", "--engine", "ray"]) == 0
        assert capsys.readouterr().out == want
        for delta in ([], ["--delta", "0.9"]):  # the ranked table too, byte for byte
            assert main(["query", str(single.path), str(path), *delta]) == 0
            want = capsys.readouterr().out
            assert main(["query", str(sharded), str(path), "--engine", "ray", *delta]) == 0
            assert capsys.readouterr().out == want and "similar" in want
        assert ray.is_initialized()  # the CLI reused this cluster and did not shut it down


def test_killed_actor_is_replaced_and_the_query_repeated(indexes):
    single, sharded = indexes
    q = load_query(QUERIES[-1])  # walk, the default method
    local = run_query(single, q)
    with RayLibrary(sharded, retries=1) as library:
        os.kill(library.pids()[0], signal.SIGKILL)  # dies before the query: its start is retried
        remote = library.query(q)
        assert json.dumps(remote.to_json()) == json.dumps(local.to_json())
        pids = library.pids()
        assert len(set(pids)) == 4
        os.kill(pids[2], signal.SIGKILL)  # the actor holding shard 3's distances dies
        got = remote.to_json(1.3 * local.delta)  # a re-threshold: must repeat the query on a new actor
        assert json.dumps(got) == json.dumps(local.to_json(1.3 * local.delta))
        assert library.pids()[2] != pids[2]


def test_killed_actor_without_retries_fails_in_one_line_never_partial(indexes):
    _, sharded = indexes
    q = load_query(QUERIES[-1])
    with RayLibrary(sharded, retries=0) as library:
        remote = library.query(q)
        os.kill(library.pids()[1], signal.SIGKILL)
        with pytest.raises(MocapError) as err:
            remote.to_json()
    message = str(err.value)
    assert "\n" not in message and message.startswith("shard s00001: its actor failed")
    assert "no result returned" in message


def test_damaged_shard_named_before_any_query(indexes, tmp_path):
    _, sharded = indexes
    copy = tmp_path / "copy"
    shutil.copytree(sharded, copy)
    victim = load_catalogue(copy).shards[3]
    manifest = copy / victim.folder / "manifest.json"
    manifest.write_bytes(manifest.read_bytes().replace(b'"frames": ', b'"frames":  ', 1))
    with pytest.raises(MocapError, match=f"shard {victim.name}: checksum mismatch"):
        RayLibrary(copy)


def test_browser_query_function_gives_the_one_process_matches_and_labels(indexes):
    """The browser's --ray path: Match objects (entry numbers of the browser's own index, unrounded
    scores) and per-motion cover labels equal to the one-process result's."""
    from mocapsphere_core.distributed.ray_engine import browser_query_function

    single, sharded = indexes
    run = browser_query_function(None, sharded)  # this module's cluster is reused, not shut down
    for method in ("paper", DEFAULT_METHOD):
        q = load_query(QUERIES[-1])
        q.method = method
        local = run_query(single, q)
        remote = run(single, q)
        assert (remote.delta, remote.auto_delta, remote.poses) == (local.delta, local.auto_delta, local.poses)
        for delta in (None, 1.2 * local.delta):
            want = local.at_delta(delta)
            assert remote.at_delta(delta) == want and want
            for m in want[:3]:
                assert (remote.labels_for(m.entry, delta) == local.labels_for(m.entry, delta)).all()
    assert ray.is_initialized()


def test_ray_incremental_index_rewrites_only_the_changed_shard(cluster, tmp_path, cmu_files):
    from mocapsphere_core.distributed.ray_engine import build_with_ray

    lib = tmp_path / "lib" / "bvh"
    lib.mkdir(parents=True)
    chosen = [f for f in cmu_files if f.name.startswith("02_")][:6]
    for f in chosen[:-1]:
        (lib / f.name).symlink_to(f)
    shutil.copy2(chosen[-1], lib / chosen[-1].name)
    first = build_with_ray(lib.parent, tmp_path / "sh", shard_frames=3000)
    single = build_index(lib.parent, tmp_path / "single", workers=1)
    assert len(first.shards) >= 3
    assert (load_sharded(tmp_path / "sh").features == single.features).all()
    info = (lib / chosen[-1].name).stat()
    os.utime(lib / chosen[-1].name, ns=(info.st_atime_ns, info.st_mtime_ns + 10**9))
    second = build_with_ray(lib.parent, tmp_path / "sh", shard_frames=3000)
    changed = [a.name for a, b in zip(first.shards, second.shards) if a.folder != b.folder]
    assert changed == [first.shards[-1].name]  # the copied file sorts last: the last shard holds it
    assert sorted(p.name for p in (tmp_path / "sh" / "shards").iterdir()) == \
        sorted(Path(s.folder).name for s in second.shards)
    assert (load_sharded(tmp_path / "sh").features == single.features).all()
    assert ray.is_initialized()  # the module's cluster was reused, not shut down


def test_shard_failing_its_array_checksum_in_the_actor_is_named(indexes, tmp_path):
    _, sharded = indexes
    copy = tmp_path / "copy"
    shutil.copytree(sharded, copy)
    victim = load_catalogue(copy).shards[2]
    matrix = next((copy / victim.folder).glob("features-*.npy"))  # manifest intact: only the actor sees it
    data = bytearray(matrix.read_bytes())
    data[-7] ^= 0xFF
    matrix.write_bytes(bytes(data))
    with RayLibrary(copy) as library:
        with pytest.raises(MocapError, match=f"shard {victim.name}: frame array 'features' checksum mismatch"):
            library.query(load_query(QUERIES[-1]))


def test_worker_killed_while_indexing_is_retried(cluster, tmp_path, cmu_files, monkeypatch):
    """A Ray worker process that dies in the middle of a batch of files: Ray runs the task again
    and the index is complete and equal to one process's."""
    from mocapsphere_core.distributed import ray_engine

    lib = tmp_path / "lib" / "bvh"
    lib.mkdir(parents=True)
    for f in [f for f in cmu_files if f.name.startswith("02_")][:4]:
        (lib / f.name).symlink_to(f)
    real = ray_engine._remote("extract")._function  # the task's plain Python function
    marker = tmp_path / "killed-once"

    @ray.remote(num_returns=2, max_retries=3)
    def dying_extract(tasks):
        if not marker.exists():
            marker.touch()
            os._exit(1)  # the worker process dies mid-task, once
        return real(tasks)

    monkeypatch.setitem(ray_engine._REMOTE, "extract", dying_extract)
    catalogue = ray_engine.build_with_ray(lib.parent, tmp_path / "sh", shard_frames=3000)
    assert marker.exists() and catalogue.motions == 4 and not catalogue.errors
    single = build_index(lib.parent, tmp_path / "single", workers=1)
    assert (load_sharded(tmp_path / "sh").features == single.features).all()


def test_unreachable_cluster_address_fails_in_one_line_without_hanging(indexes):
    import subprocess
    import sys

    _, sharded = indexes
    proc = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "query", str(sharded), str(QUERIES[-1]),
                           "--engine", "ray", "--address", "127.0.0.1:1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["mocapsphere: cannot reach the Ray cluster at 127.0.0.1:1: "
                                                "Connection refused"]


def test_actor_replaced_after_reindexing_never_mixes_versions(indexes, tmp_path):
    """A session pins the shard versions it opened: when the index is rebuilt under it and an actor
    must be replaced, the new actor refuses the changed shard instead of answering from it."""
    _, sharded = indexes
    copy = tmp_path / "copy"
    shutil.copytree(sharded, copy)
    with RayLibrary(copy) as library:
        remote = library.query(load_query(QUERIES[-1]))
        victim = library.catalogue.shards[1]
        shutil.rmtree(copy / victim.folder)  # as a re-index removes a replaced shard's old folder
        os.kill(library.pids()[1], signal.SIGKILL)
        with pytest.raises(MocapError, match=f"shard {victim.name}: missing"):
            remote.to_json()
