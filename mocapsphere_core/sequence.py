"""Cover Sequences: simplification and the Remark / part sequence search.

Simplification follows the paper's example ``[0,0,1,1,0,2,2,0,3,4,4] -> [1,2,3,4]``: the 0s are
dropped FIRST and the remaining runs are then collapsed, so two runs of the same pose separated only by
uncovered frames collapse into one element (``[1,0,1,2] -> [1,2]``). Each simplified element keeps the
first and last frame of the span it collapsed (the 0s inside that span included).

Everything here works on whole arrays; the only Python loops are over a pattern's length.
"""

from __future__ import annotations

import numpy as np

from .errors import MocapError


def _as_labels(labels) -> np.ndarray:
    labels = np.asarray(labels)
    if labels.ndim != 1:
        raise MocapError(f"labels must be one-dimensional, got shape {labels.shape}")
    if labels.size and not np.issubdtype(labels.dtype, np.integer):
        raise MocapError(f"labels must be integers, got dtype {labels.dtype}")
    return labels


def simplify_many(labels, row_starts) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Simplify many concatenated Cover Sequences at once (no run crosses a motion boundary).

    Args:
        labels: ``(n,)`` int labels of all motions concatenated (0 = uncovered).
        row_starts: ``(motions + 1,)`` int row offsets; motion i = rows ``row_starts[i]:row_starts[i+1]``.
    Returns:
        ``(values, starts, ends, motion)``, each ``(elements,)``: the pose of each simplified element,
        the first and last ROW of its collapsed span (global rows, not per-motion frames), and the
        motion it belongs to. Elements are in row order, so each motion's elements are contiguous.
    """
    labels = _as_labels(labels)
    row_starts = np.asarray(row_starts, dtype=np.int64)
    rows = np.flatnonzero(labels)  # (c,) covered rows: dropping the 0s first
    motion = np.searchsorted(row_starts, rows, side="right") - 1
    return simplify_covered(rows, labels[rows], motion)


def simplify_covered(rows, values, motion) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The core of :func:`simplify_many`, given only the covered rows (the 0s already dropped).

    Args:
        rows: ``(c,)`` ascending covered rows; values: ``(c,)`` their poses; motion: ``(c,)`` their motions.
    Returns:
        ``(values, starts, ends, motion)`` per simplified element, as :func:`simplify_many`.
    """
    return simplify_runs(rows, rows, values, motion)


def simplify_runs(starts, ends, values, motion) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`simplify_covered` given the covered rows as runs (the same answer, from far fewer items).

    Args:
        starts, ends: ``(r,)`` ascending first and last row of each run of covered rows of one pose in
            one motion (a row is a run of 1: ``starts is ends``); values: ``(r,)`` their poses;
            motion: ``(r,)`` their motions.
    Returns:
        ``(values, starts, ends, motion)`` per simplified element, as :func:`simplify_many`.
    """
    # A new element starts where the pose changes or a new motion begins.
    new = np.empty(starts.size, dtype=bool)
    if starts.size:
        new[0] = True
        np.not_equal(values[1:], values[:-1], out=new[1:])
        new[1:] |= motion[1:] != motion[:-1]
    first = np.flatnonzero(new)
    last = np.empty_like(first)
    last[:-1] = first[1:] - 1
    if first.size:
        last[-1] = starts.size - 1
    return values[first], starts[first], ends[last], motion[first]


def simplify(labels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Simplify one Cover Sequence.

    Args:
        labels: ``(n,)`` int labels of one motion's frames (0 = uncovered).
    Returns:
        ``(values, starts, ends)``, each ``(elements,)``: pose numbers with 0s dropped and runs collapsed,
        and the first / last frame index of each element's span.
        ``[0,0,1,1,0,2,2,0,3,4,4]`` -> values ``[1,2,3,4]``, starts ``[2,5,8,9]``, ends ``[3,6,8,10]``.
    """
    labels = _as_labels(labels)
    values, starts, ends, _ = simplify_many(labels, np.array([0, labels.size], dtype=np.int64))
    return values, starts, ends


def find_occurrences(values, pattern, groups=None) -> np.ndarray:
    """Start indices of every contiguous occurrence of ``pattern`` in ``values``.

    Args:
        values: ``(e,)`` simplified sequence.
        pattern: ``(L,)`` sequence to find, ``L >= 1``.
        groups: optional ``(e,)`` non-decreasing group ids (the motion of each element); an occurrence
            must lie inside one group.
    Returns:
        ``(k,)`` int64 ascending start indices (a numpy array; ``list()`` it if needed).
    """
    values = np.asarray(values)
    pattern = np.asarray(pattern)
    if pattern.ndim != 1 or pattern.size == 0:
        raise MocapError("a search pattern must be a non-empty one-dimensional sequence")
    length = pattern.size
    count = values.size - length + 1
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    hit = values[:count] == pattern[0]
    for j in range(1, length):  # loop over the pattern, vectorised over the sequence
        hit &= values[j:j + count] == pattern[j]
    if groups is not None and length > 1:
        groups = np.asarray(groups)
        hit &= groups[:count] == groups[length - 1:length - 1 + count]
    return np.flatnonzero(hit).astype(np.int64)


def patterns_by_length(patterns) -> list[tuple[int, list[np.ndarray]]]:
    """``[(length, [pattern (length,), ...]), ...]``: ``patterns`` grouped by length, in order of first
    appearance (a search reports each group's occurrences with that group's length)."""
    groups: dict[int, list[np.ndarray]] = {}
    for pat in patterns:
        pat = np.asarray(pat)
        if pat.ndim != 1 or pat.size == 0:
            raise MocapError("a search pattern must be a non-empty one-dimensional sequence")
        groups.setdefault(int(pat.size), []).append(pat)
    return list(groups.items())


def find_any_occurrence(values, patterns, groups=None) -> np.ndarray:
    """Start indices of every contiguous occurrence of any of ``patterns`` in ``values``: what
    :func:`find_occurrences` gives for each pattern, merged (ascending, each start once).

    Patterns of one length are found together: each window of that many elements is read as one
    integer (its values as digits in base ``max + 1``) and compared with the patterns' integers, one
    pass per window element instead of one per pattern and element (a cyclic 4-pose query searches
    4 rotations and 12 part sequences: 68 passes over the sequence -> 7 and 2 lookups).

    Args:
        values: ``(e,)`` simplified sequence of non-negative pose numbers.
        patterns: sequences to find, each of length ``>= 1``.
        groups: optional ``(e,)`` non-decreasing group ids; an occurrence lies inside one group.
    """
    values = np.asarray(values)
    found = [np.zeros(0, dtype=np.int64)]
    for length, pats in patterns_by_length(patterns):  # loop over pattern lengths (one or two)
        count = values.size - length + 1
        if count <= 0:
            continue
        base = int(max(int(values.max()), max(int(p.max()) for p in pats))) + 1
        if min(int(p.min()) for p in pats) < 0 or (values.size and int(values.min()) < 0) or \
                length * np.log2(base) > 62:  # no exact integer code: pattern by pattern
            found += [find_occurrences(values, p, groups) for p in pats]
            continue
        code = values[:count].astype(np.int64)
        for j in range(1, length):  # loop over the window's elements, vectorised over the sequence
            code *= base
            code += values[j:j + count]
        targets = [sum(int(x) * base ** (length - 1 - k) for k, x in enumerate(p.tolist())) for p in pats]
        if base ** length <= 1 << 16:  # a table of every code (poses 1..p: 5^4 = 625 entries for p = 4)
            table = np.zeros(base ** length, dtype=bool)
            table[targets] = True
            hit = table[code]
        else:
            hit = np.isin(code, np.array(targets, dtype=np.int64))
        if groups is not None and length > 1:
            groups = np.asarray(groups)
            hit &= groups[:count] == groups[length - 1:length - 1 + count]
        found.append(np.flatnonzero(hit).astype(np.int64))
    # one length: each start matches one pattern at most, already ascending
    return found[1] if len(found) == 2 else np.unique(np.concatenate(found))


def remark_sequence(p: int) -> tuple[int, ...]:
    """The Remark Sequence ``(1, ..., p)``."""
    return tuple(range(1, p + 1))


def part_sequences(p: int) -> list[tuple[int, ...]]:
    """The part sequences of the Remark Sequence ``[1..p]``: it with one element removed.

    Only for ``p >= 3`` (a part sequence of 1 or 2 poses would make "main similar" nearly meaningless),
    so ``p < 3`` gives ``[]``. Ordered by the removed element: ``p=3`` -> ``[(2,3), (1,3), (1,2)]``.
    """
    if p < 3:
        return []
    full = remark_sequence(p)
    return [full[:k] + full[k + 1:] for k in range(p)]


def any_order_sequences(p: int) -> tuple[list[tuple[int, ...]], list[tuple[int, ...]]]:
    """``(full, parts)``: every order of the poses ``1..p``, and every order of any ``p - 1`` of them
    (sorted): the Remark and part sequences of a query whose key poses may come in any order."""
    from itertools import combinations, permutations

    poses = remark_sequence(p)
    return (sorted(permutations(poses)),
            sorted(order for some in combinations(poses, p - 1) for order in permutations(some)))


def interchangeable_patterns(patterns, classes) -> list[tuple[int, ...]]:
    """Every pattern with each pose replaced by any pose of its class, without a pose repeated next
    to itself (a simplified sequence never holds one), sorted and without duplicates.

    Args:
        patterns: label patterns (tuples of 1-based poses).
        classes: per pose ``k`` (index ``k - 1``), the poses it may stand for, itself included.
    """
    from itertools import product

    out = set()
    for pat in patterns:
        for variant in product(*[sorted(classes[x - 1]) for x in pat]):  # at most a few per pose
            if all(variant[k] != variant[k + 1] for k in range(len(variant) - 1)):
                out.add(tuple(int(x) for x in variant))
    return sorted(out)


def occurrence_ranges(starts, ends, indices, length: int) -> np.ndarray:
    """Frame ranges of occurrences: ``(k, 2)`` int64 rows ``[starts[i], ends[i + length - 1]]``.

    Args:
        starts, ends: ``(e,)`` element spans from :func:`simplify` (frames) or :func:`simplify_many` (rows).
        indices: ``(k,)`` occurrence start indices from :func:`find_occurrences`.
        length: the pattern length.
    """
    indices = np.asarray(indices, dtype=np.int64)
    return np.stack([np.asarray(starts)[indices], np.asarray(ends)[indices + length - 1]], axis=1).astype(
        np.int64).reshape(-1, 2)
