"""sequence: simplification (paper's example), search, part sequences."""

import numpy as np

from mocapsphere_core.sequence import (find_occurrences, occurrence_ranges, part_sequences, simplify,
                                       simplify_many)


def test_paper_example():
    values, starts, ends = simplify([0, 0, 1, 1, 0, 2, 2, 0, 3, 4, 4])
    assert values.tolist() == [1, 2, 3, 4]
    assert starts.tolist() == [2, 5, 8, 9]
    assert ends.tolist() == [3, 6, 8, 10]


def test_zeros_dropped_before_collapsing():
    values, starts, ends = simplify([1, 0, 1, 2])
    assert values.tolist() == [1, 2] and starts.tolist() == [0, 3] and ends.tolist() == [2, 3]


def test_empty_and_all_zero():
    for labels in ([], [0, 0, 0]):
        values, starts, ends = simplify(np.array(labels, dtype=np.int16))
        assert values.size == starts.size == ends.size == 0


def test_simplify_many_respects_motion_boundaries():
    labels = np.array([1, 1, 0, 1, 2, 0, 0], dtype=np.int16)  # motions rows 0:3, 3:5, 5:7
    values, starts, ends, motion = simplify_many(labels, [0, 3, 5, 7])
    assert values.tolist() == [1, 1, 2]  # the 1s on both sides of the boundary stay apart
    assert motion.tolist() == [0, 1, 1]
    assert starts.tolist() == [0, 3, 4] and ends.tolist() == [1, 3, 4]


def test_find_occurrences():
    values = np.array([1, 2, 3, 1, 2, 1, 2, 3])
    assert find_occurrences(values, [1, 2, 3]).tolist() == [0, 5]
    assert find_occurrences(values, [2]).tolist() == [1, 4, 6]
    assert find_occurrences(values, [1, 2, 3, 4, 5, 6, 7, 8, 9]).tolist() == []
    groups = np.array([0, 0, 1, 1, 1, 1, 1, 1])  # the first occurrence straddles two groups
    assert find_occurrences(values, [1, 2, 3], groups).tolist() == [5]


def test_part_sequences():
    assert part_sequences(2) == [] and part_sequences(1) == []
    assert part_sequences(3) == [(2, 3), (1, 3), (1, 2)]
    assert part_sequences(4) == [(2, 3, 4), (1, 3, 4), (1, 2, 4), (1, 2, 3)]


def test_occurrence_ranges():
    values, starts, ends = simplify([0, 0, 1, 1, 0, 2, 2, 0, 3, 4, 4])
    idx = find_occurrences(values, [1, 2, 3, 4])
    assert occurrence_ranges(starts, ends, idx, 4).tolist() == [[2, 10]]
    idx = find_occurrences(values, [2, 3])
    assert occurrence_ranges(starts, ends, idx, 2).tolist() == [[5, 8]]


def test_search_is_vectorised_against_naive():
    rng = np.random.default_rng(0)
    values = rng.integers(1, 4, size=2000)
    pattern = [1, 2, 3]
    naive = [i for i in range(len(values) - 2) if list(values[i:i + 3]) == pattern]
    assert find_occurrences(values, pattern).tolist() == naive


def test_any_occurrence_is_every_patterns_occurrences_merged():
    """Patterns of one length found together (each window read as one integer, looked up in a table
    of the patterns' integers, or np.isin for large codes) give what each pattern gives alone, merged:
    known answers, then random sequences with planted occurrences, groups, mixed lengths and pose
    numbers past the table's reach."""
    from mocapsphere_core.sequence import find_any_occurrence

    values = np.array([1, 2, 3, 4, 1, 2, 3, 4, 2, 3, 4, 1])
    rotations = [(1, 2, 3, 4), (2, 3, 4, 1), (3, 4, 1, 2), (4, 1, 2, 3)]
    assert find_any_occurrence(values, rotations).tolist() == [0, 1, 2, 3, 4, 8]
    groups = np.array([0] * 6 + [1] * 6)
    assert find_any_occurrence(values, rotations, groups).tolist() == [0, 1, 2, 8]  # inside one group
    assert find_any_occurrence(values, [(2, 4), (1, 3)]).size == 0
    assert find_any_occurrence(values, [(3, 4), (1,)]).tolist() == [0, 2, 4, 6, 9, 11]  # two lengths
    assert find_any_occurrence(values[:2], rotations).size == 0
    rng = np.random.default_rng(3)
    for _ in range(400):
        p = int(rng.choice([2, 4, 6, 300]))  # 300^3 codes: past the table, np.isin
        n = int(rng.integers(0, 150))
        vals = rng.integers(1, p + 1, n)
        length = int(rng.integers(1, 5))
        pats = [tuple(int(x) for x in rng.integers(1, p + 1, length)) for _ in range(int(rng.integers(1, 6)))]
        if n >= length:
            at = int(rng.integers(0, n - length + 1))
            vals[at:at + length] = pats[0]
        grp = np.sort(rng.integers(0, 4, n)) if rng.random() < 0.7 else None
        want = np.unique(np.concatenate([np.zeros(0, np.int64)] + [find_occurrences(vals, q, grp) for q in pats]))
        got = find_any_occurrence(vals, pats, grp)
        assert got.dtype == np.int64 and np.array_equal(got, want)
