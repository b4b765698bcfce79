"""Column-major frame arrays (layout.py), the cover kernel on either layout, and BLAS kept to one
thread (blas.py): every answer bit-identical whatever the memory order."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from mocapsphere_core import blas, cover, layout
from mocapsphere_core.index import index_from_features


def _rows(n=5000, d=24, seed=0):
    return np.random.default_rng(seed).normal(size=(n, d)).astype(np.float32)


def test_stack_writes_the_stored_layout_with_the_same_rows():
    blocks = [_rows(7, 24, 1), _rows(0, 24, 2), _rows(12, 24, 3)]
    features = layout.stack("features", blocks, 24)
    hands = layout.stack("hands", [b[:, :6] for b in blocks], 6)
    assert features.flags.f_contiguous and not features.flags.c_contiguous
    assert hands.flags.c_contiguous and not hands.flags.f_contiguous
    np.testing.assert_array_equal(features, np.concatenate(blocks))
    assert layout.stack("channels", [], 4).shape == (0, 4)


def test_checksum_bytes_are_row_major_whatever_the_layout():
    a = _rows(300, 24)
    f = np.asfortranarray(a)
    chunks = b"".join(bytes(c) for c in layout.row_major_chunks(f, rows=64))
    assert chunks == a.tobytes()
    assert hashlib.sha256(chunks).hexdigest() == hashlib.sha256(a.tobytes()).hexdigest()


@pytest.mark.parametrize("name,width", [("features", 24), ("hands", 6), ("feet", 1)])
@pytest.mark.parametrize("sizes", [[7, 0, 12, 300, 1, 45], [1], [0], [], [700]])
def test_save_blocks_writes_the_bytes_of_np_save_of_the_stack(monkeypatch, tmp_path, name, width, sizes):
    # chunks of 64 rows: blocks smaller than, spanning and larger than a chunk
    monkeypatch.setattr(layout, "SAVE_CHUNK_ROWS", 64)
    blocks = [_rows(n, width, seed=i) for i, n in enumerate(sizes)]
    want = tmp_path / "want.npy"
    stacked = layout.stack(name, blocks, width)
    np.save(want, stacked)
    got = tmp_path / "got.npy"
    with open(got, "wb") as handle:
        digest = layout.save_blocks(handle, name, list(blocks), width)
    assert got.read_bytes() == want.read_bytes()
    assert digest == hashlib.sha256(np.ascontiguousarray(stacked).tobytes()).hexdigest()
    loaded = np.load(got, mmap_mode="r")
    assert layout.has_layout(name, loaded) and np.array_equal(loaded, stacked)


def test_save_blocks_frees_each_block_once_written_and_never_holds_the_stack(monkeypatch, tmp_path):
    import tracemalloc

    monkeypatch.setattr(layout, "SAVE_CHUNK_ROWS", 4096)
    blocks = [_rows(1000, 24, seed=i) for i in range(400)]  # 38 MB, referenced by the list alone
    size = sum(b.nbytes for b in blocks)
    tracemalloc.start()
    try:
        with open(tmp_path / "f.npy", "wb") as handle:
            layout.save_blocks(handle, "features", blocks, 24)
        current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert blocks == []  # consumed
    assert peak < size / 8  # a chunk at a time: never the stacked copy (which would be `size` more)
    assert np.load(tmp_path / "f.npy", mmap_mode="r").shape == (400_000, 24)


def test_an_in_memory_index_takes_the_stored_layout():
    idx = index_from_features([("a.bvh", _rows(40), 1 / 30, 0), ("b.bvh", _rows(20, seed=5), 1 / 30, 0)],
                              arrays={"channels": [_rows(40, 4), _rows(20, 4, 6)]})
    assert idx.features.flags.f_contiguous and idx.array("channels").flags.f_contiguous
    np.testing.assert_array_equal(idx.motion_features(1), _rows(20, seed=5))


@pytest.mark.parametrize("centres_per_pose", [1, 2, 3])
def test_pose_minimum_is_bit_identical_on_either_layout_and_dtype(centres_per_pose):
    rng = np.random.default_rng(centres_per_pose)
    x, ch = _rows(), _rows(5000, 4, 9)
    w = np.float32([1.0, 6.0, 6.0, 0.5])
    centres = [rng.normal(size=(centres_per_pose, 28)).astype(np.float32) for _ in range(4)]
    scales = np.float32([1.0, 1.3, 0.8, 2.0])
    table = cover.row_norms_sq(x) + cover.row_norms_sq(ch * w[None, :])
    want = cover.pose_minimum(x, centres, scales=scales, extra=((ch, w),), row_sq=table, block_rows=512)
    for xs, cs in ((np.asfortranarray(x), np.asfortranarray(ch)), (x.astype(np.float64), ch[:, ::1])):
        got = cover.pose_minimum(xs, centres, scales=scales, extra=((cs, w),), row_sq=table, block_rows=512)
        assert all(np.array_equal(a, b) for a, b in zip(want, got))
        # the channels' part of ||row||^2 summed per block equals the table, bit for bit
        got = cover.pose_minimum(xs, centres, scales=scales, extra=((cs, w),), feature_sq=cover.row_norms_sq(x),
                                 block_rows=512)
        assert all(np.array_equal(a, b) for a, b in zip(want, got))
    # one centre in all: BLAS takes a vector product, whose rounding follows the rows
    one = [centres[0][:1, :24]]
    assert all(np.array_equal(a, b) for a, b in zip(cover.pose_minimum(x, one), cover.pose_minimum(
        np.asfortranarray(x), one)))


@pytest.mark.skipif(not blas.AVAILABLE, reason="numpy's OpenBLAS has no per-thread setting")
def test_one_blas_thread_inside_the_block_and_the_previous_count_after_it():
    previous = blas._LOCAL(2)
    try:
        with blas.one_thread():
            assert blas._LOCAL(1) == 1  # returns the count in force: one
        assert blas._LOCAL(2) == 2  # restored
    finally:
        blas._LOCAL(previous)


def test_take_rows_is_fancy_indexing_for_either_layout_and_a_memory_map(tmp_path):
    rng = np.random.default_rng(2)
    a = rng.standard_normal((500, 6)).astype(np.float32)
    np.save(tmp_path / "a.npy", a)
    mapped = np.load(tmp_path / "a.npy", mmap_mode="r")
    rows = rng.integers(0, 500, 300)
    for source in (a, np.asfortranarray(a), mapped, a[:, :4], a[::2]):
        got = layout.take_rows(source, rows % len(source))
        np.testing.assert_array_equal(got, np.asarray(source)[rows % len(source)])
        assert got.dtype == np.float32 and got.shape == (300, source.shape[1])
    assert layout.take_rows(a, np.array([], np.int64)).shape == (0, 6)


@pytest.mark.skipif(not blas.AVAILABLE, reason="numpy's OpenBLAS has no per-thread setting")
def test_one_blas_thread_stays_one_until_the_last_block_on_any_thread_ends():
    """Two threads' blocks overlapping (A enters, B enters, A leaves, B leaves): BLAS stays at one
    thread until B leaves, then the count before A's block is back (each block restoring its own let
    B's products run on two threads, which changed their rounding from run to run)."""
    import threading

    previous = blas._LOCAL(2)
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    seen = {}

    def a():
        with blas.one_thread():
            a_in.set()
            b_in.wait(5)
        a_out.set()

    def b():
        a_in.wait(5)
        with blas.one_thread():
            b_in.set()
            a_out.wait(5)
            seen["inside, after A left"] = blas._LOCAL(1)
        seen["after both"] = blas._LOCAL(2)

    try:
        threads = [threading.Thread(target=a), threading.Thread(target=b)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(10)
        assert seen == {"inside, after A left": 1, "after both": 2}
    finally:
        blas._LOCAL(previous)
