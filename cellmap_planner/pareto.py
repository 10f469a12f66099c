"""Exact dominance filters on integer objective vectors (numpy, no ROS)."""

import numpy as np

__all__ = ['front_rows', 'lex_order', 'nondominated_mask', 'nondominated_sorted_groups']

# Rows of pairwise comparisons done at once by the general filter.
_PAIR_CHUNK = 1 << 22


def lex_order(vals, groups=None):
    """
    Return the permutation sorting rows lexicographically (by ``groups`` first).

    ``vals`` has shape (n, D); ties keep their input order.
    """
    keys = [vals[:, k] for k in range(vals.shape[1] - 1, -1, -1)]
    if groups is not None:
        keys.append(groups)
    return np.lexsort(keys)


def nondominated_sorted_groups(groups, vals):
    """
    Return the mask of rows not weakly dominated by an earlier row of their group.

    Rows must be sorted by ``groups`` and then lexicographically by ``vals``
    (shape (n, D)).  In that order a row can only be weakly dominated by an
    earlier one, so the mask keeps exactly one copy of every non-dominated
    vector of each group: the first.
    """
    n = len(groups)
    keep = np.ones(n, dtype=bool)
    if n < 2:
        return keep
    start = np.ones(n, dtype=bool)
    start[1:] = groups[1:] != groups[:-1]
    if vals.shape[1] == 2:
        # Sorted by f1, a row survives iff its f2 is below every earlier f2 of its group:
        # a segmented running minimum, done as one global running minimum by shifting
        # each group below all earlier ones.
        f2 = vals[:, 1].astype(np.int64)
        lo, hi = int(f2.min()), int(f2.max())
        gid = np.cumsum(start) - 1
        span = hi - lo + 1
        if (int(gid[-1]) + 1) * span < 2 ** 62:
            key = (f2 - lo) - gid * span
            prev = np.minimum.accumulate(key)
            keep[1:] = key[1:] < prev[:-1]
            return keep
    # General case: compare every row with the earlier rows of its group.
    first = np.maximum.accumulate(np.where(start, np.arange(n), 0))
    earlier = np.arange(n) - first
    rows_per_chunk = max(1, _PAIR_CHUNK // max(1, int(earlier.max())))
    for lo in range(0, n, rows_per_chunk):
        rows = np.arange(lo, min(n, lo + rows_per_chunk))
        cnt = earlier[rows]
        if not cnt.any():
            continue
        i = np.repeat(rows, cnt)
        j = first[i] + (np.arange(len(i)) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        dominated = (vals[j] <= vals[i]).all(axis=1)
        keep[np.unique(i[dominated])] = False
    return keep


def nondominated_mask(vals):
    """
    Return the mask of rows whose vector is not dominated by any other row.

    Duplicates of a non-dominated vector are all kept (unlike
    :func:`nondominated_sorted_groups`).
    """
    vals = np.asarray(vals)
    if len(vals) == 0:
        return np.zeros(0, dtype=bool)
    uniq, inverse = np.unique(vals, axis=0, return_inverse=True)
    keep = nondominated_sorted_groups(np.zeros(len(uniq), dtype=np.int64), uniq)
    return keep[inverse.ravel()]


def front_rows(ids, vals, merge):
    """
    Return ``(front, ids, row)``: the labels ``ids`` (vectors ``vals``) grouped by front row.

    ``vals`` are the labels of the start cells, each cell's rows already
    ascending and non-dominated; with ``merge`` (several start cells) the
    dominated ones are dropped and the rest sorted.  ``front`` holds the
    distinct vectors ascending, ``row[i]`` the front row of ``ids[i]``.
    """
    if merge:
        keep = nondominated_mask(vals)
        ids, vals = ids[keep], vals[keep]
        order = lex_order(vals)
        ids, vals = ids[order], vals[order]
    new_row = np.ones(len(ids), dtype=bool)
    new_row[1:] = (vals[1:] != vals[:-1]).any(axis=1)
    return vals[new_row], ids, np.cumsum(new_row) - 1
