"""The hand check's fast counting (integer window counts, one log per distinct count) gives what its
plain statement over trailing sums gives, on random rows of several motions."""

import numpy as np

from mocapsphere_core.hand_activity import RAISED_FRACTION, hand_reversals, wrist_raised
from mocapsphere_core.methods.window_checks import OSCILLATION_TOLERANCE, HandCheck, _span
from mocapsphere_core.root_checks import trailing_sum, trailing_window


def test_hand_check_equals_its_statement_over_trailing_sums():
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(40):
        n = int(rng.integers(1, 500))
        motion = np.sort(rng.integers(0, 5, n))
        hands = (rng.standard_normal((n, 6)) * 0.4).astype(np.float32)
        step = rng.choice([1 / 30, 4 / 120], n)
        check = HandCheck(duration=float(rng.uniform(0.2, 3)), raised=tuple(bool(x) for x in rng.random(2) < 0.5),
                          reversals=tuple(float(x) for x in rng.integers(0, 8, 2)))
        span = _span(check.duration, step)
        _, count = trailing_window(motion, span)
        up = np.stack([trailing_sum(c, motion, span) for c in wrist_raised(hands).T], axis=1)
        flips = hand_reversals(hands, motion, step)
        counts = np.stack([trailing_sum(c, motion, span) for c in flips.T], axis=1)
        ratio = np.abs(np.log((counts + 1.0) / (np.asarray(check.reversals) + 1.0))).max(axis=1)
        want = ((up >= RAISED_FRACTION * count[:, None]) != np.asarray(check.raised)).any(axis=1)
        want |= ratio > OSCILLATION_TOLERANCE
        penalty, off = check.compare(np.zeros((n, 4), np.float32), hands, motion, step)
        np.testing.assert_array_equal(off, want)
        assert not penalty.any()
        seen |= set(off.tolist())
    assert seen == {True, False}  # not vacuous
