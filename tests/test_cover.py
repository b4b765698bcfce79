"""cover: distances against a naive cdist reference, labels, ties, delta validation."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from mocapsphere_core import cover
from mocapsphere_core.cover import cover_labels, nearest_pose, nearest_pose_distances
from mocapsphere_core.errors import MocapError


def _unit_features(rng, n):
    """(n, 24) float32 made of 8 unit 3-vectors, like real limb features."""
    v = rng.normal(size=(n, 8, 3))
    return (v / np.linalg.norm(v, axis=2, keepdims=True)).reshape(n, 24).astype(np.float32)


def test_distances_match_cdist_reference():
    rng = np.random.default_rng(1)
    feats = _unit_features(rng, 1000)
    centres = [feats[[3, 70]], feats[[500]], _unit_features(rng, 3)]
    got = nearest_pose_distances(feats, centres, block_rows=128)  # several blocks + a ragged last one
    ref = np.stack([cdist(feats.astype(np.float64), c.astype(np.float64)).min(axis=1) for c in centres], axis=1)
    assert got.shape == (1000, 3) and got.dtype == np.float32
    np.testing.assert_allclose(got, ref, atol=2e-3)
    assert got[3, 0] < 2e-3 and got[500, 1] < 2e-3  # a centre's own frame is at ~0, never NaN


def test_distances_read_a_memmap(tmp_path):
    rng = np.random.default_rng(2)
    feats = _unit_features(rng, 300)
    mm = np.memmap(tmp_path / "f.bin", dtype=np.float32, mode="w+", shape=feats.shape)
    mm[:] = feats
    centres = [feats[[1]], feats[[2, 3]]]
    np.testing.assert_allclose(nearest_pose_distances(mm, centres), nearest_pose_distances(feats, centres))


def test_labels_threshold_and_mask():
    d = np.array([[0.1, 0.5], [0.7, 0.3], [0.9, 0.8], [0.2, 0.2], [0.4, 0.6]], dtype=np.float32)
    lab = cover_labels(d, 0.5)
    assert lab.dtype == np.int16
    assert lab.tolist() == [1, 2, 0, 1, 1]  # row 3 is a tie: the lower pose number wins
    assert cover_labels(d, 0.5, valid_mask=np.array([True, False, True, True, False])).tolist() == [1, 0, 0, 1, 0]
    assert cover_labels(d, 0.1).tolist() == [1, 0, 0, 0, 0]  # <= delta is covered


def test_nearest_pose_is_delta_independent():
    d = np.array([[0.3, 0.2, 0.2]], dtype=np.float32)
    best, mind = nearest_pose(d)
    assert best.tolist() == [2] and mind.tolist() == [pytest.approx(0.2)]


@pytest.mark.parametrize("delta", [0, -1.0, float("nan"), float("inf"), "0.5", None, True])
def test_bad_delta(delta):
    with pytest.raises(MocapError):
        cover_labels(np.zeros((2, 2), np.float32), delta)


def test_bad_centres():
    with pytest.raises(MocapError):
        nearest_pose_distances(np.zeros((4, 24), np.float32), [])
    with pytest.raises(MocapError):
        nearest_pose_distances(np.zeros((4, 24), np.float32), [np.zeros((1, 23))])


def test_zero_negatives_is_maximum_with_zero():
    from mocapsphere_core.cover import zero_negatives

    x = np.array([-1.0, -0.0, 0.0, 1e-30, -1e-30, 2.5, np.nan, -np.inf, np.inf], np.float32)
    want = np.maximum(x, 0.0)
    got = zero_negatives(x.copy())
    np.testing.assert_array_equal(got, want)  # NaN where NaN
    assert not np.signbit(got[:6]).any()  # -0.0 comes out +0.0, as from np.maximum


def _same_up_to_rounding(got, want):
    """Values within float32 rounding and the same nearest pose on all but a few rows (a near tie moves
    with the rounding): the scaled kernel's products run over whole spans, their rounding follows the
    span's width."""
    best_g, value_g = got
    best_w, value_w = want
    np.testing.assert_array_equal(np.isinf(value_g), np.isinf(value_w))
    finite = np.isfinite(value_w)
    np.testing.assert_allclose(value_g[finite], value_w[finite], rtol=2e-6, atol=1e-6)
    assert (best_g != best_w).mean() < 1e-4


@pytest.mark.parametrize("counts", [(1, 1, 1), (2, 2, 1), (1, 5, 1, 1, 1)])  # padded, padded, per-pose rows
@pytest.mark.parametrize("tables", ["unscaled", "none", "row_sq", "feature_sq", "extra_squares"])
def test_pose_minimum_spans_change_no_bit_of_the_paper(monkeypatch, counts, tables):
    """The elementwise passes run over spans of several BLAS blocks (cover.SPAN_ROWS): unscaled (the
    paper's kernel, products in block_rows pieces) every output bit must be that of one pass per
    block (SPAN_ROWS = block_rows), across spans, a ragged last span and the thread split; scaled (the
    robust and verified stage 1, each span's product one BLAS call) the same up to float32 rounding."""
    rng = np.random.default_rng(len(counts))
    n = 70_001  # 3 spans of 32768 rows at most, the last ragged; 2 threads at THREAD_ROWS = 20000
    feats = np.asfortranarray(rng.normal(size=(n, 24)).astype(np.float32))
    ch = np.asfortranarray(rng.normal(size=(n, 4)).astype(np.float32))
    w = np.float32([1.0, 6.0, 6.0, 0.5])
    centres = [rng.normal(size=(c, 28)).astype(np.float32) for c in counts]
    kwargs = {"scales": np.linspace(0.8, 1.4, len(counts)).astype(np.float32), "extra": ((ch, w),),
              "valid": rng.random(n) > 0.01, "block_rows": 512}
    if tables == "unscaled":
        kwargs = {"valid": kwargs["valid"], "block_rows": 512, "row_sq": cover.row_norms_sq(feats)}
        centres = [c[:, :24] for c in centres]
    elif tables == "row_sq":
        kwargs["row_sq"] = cover.row_norms_sq(feats) + cover.row_norms_sq(ch * w[None, :])
    elif tables == "feature_sq":
        kwargs["feature_sq"] = cover.row_norms_sq(feats)
    elif tables == "extra_squares":
        kwargs["feature_sq"] = cover.row_norms_sq(feats)
        kwargs["extra_squares"] = (cover.column_squares(ch),)
    same = (lambda a, b: all(np.array_equal(x, y) for x, y in zip(a, b))) if tables == "unscaled" else \
        (lambda a, b: _same_up_to_rounding(a, b) is None)
    monkeypatch.setattr(cover, "THREAD_ROWS", 20_000)
    got = cover.pose_minimum(feats, centres, **kwargs)
    monkeypatch.setattr(cover, "SPAN_ROWS", 512)  # one elementwise pass per product block
    want = cover.pose_minimum(feats, centres, **kwargs)
    assert same(got, want)
    assert np.isinf(got[1][~kwargs["valid"]]).all() and np.isfinite(got[1][kwargs["valid"]]).all()
    # a span never holds more than SPAN_ENTRIES product entries: the cap still gives whole blocks
    monkeypatch.setattr(cover, "SPAN_ROWS", 32768)
    monkeypatch.setattr(cover, "SPAN_ENTRIES", 3000)
    assert same(cover.pose_minimum(feats, centres, **kwargs), want)


def test_pose_minimum_with_squared_channel_tables_matches_float64():
    """``extra_squares`` (the per-index table of squared channels) gives the nearest poses and relative
    distances of a float64 reference, to a few float32 ulps; a table of the wrong shape is refused."""
    rng = np.random.default_rng(7)
    n = 9000
    feats = np.asfortranarray(rng.normal(size=(n, 24)).astype(np.float32))
    ch = np.asfortranarray(rng.normal(size=(n, 4)).astype(np.float32))
    w = np.float32([1.0, 6.0, 0.0, 0.5])
    centres = [rng.normal(size=(c, 28)).astype(np.float32) for c in (1, 3, 2)]
    scales = np.float32([0.9, 1.2, 1.5])
    squares = cover.column_squares(ch)
    assert squares.shape == (4, n) and squares.flags.c_contiguous
    np.testing.assert_array_equal(squares, (ch * ch).T)
    best, value = cover.pose_minimum(feats, centres, scales=scales, extra=((ch, w),),
                                     feature_sq=cover.row_norms_sq(feats), extra_squares=(squares,), block_rows=512)
    rows = np.concatenate([feats, ch * w[None, :]], axis=1).astype(np.float64)
    per_pose = np.stack([np.sqrt(((rows[:, None, :] - c.astype(np.float64)[None]) ** 2).sum(-1)).min(1) / s
                         for c, s in zip(centres, scales)], axis=1)
    np.testing.assert_allclose(value, per_pose.min(1), rtol=2e-5, atol=2e-5)
    clear = np.sort(per_pose, axis=1)[:, 1] - per_pose.min(1) > 1e-4  # no near tie
    np.testing.assert_array_equal(best[clear], per_pose.argmin(1)[clear] + 1)
    with pytest.raises(MocapError, match="extra_squares"):
        cover.pose_minimum(feats, centres, scales=scales, extra=((ch, w),), feature_sq=cover.row_norms_sq(feats),
                           extra_squares=(squares[:, :10],))
