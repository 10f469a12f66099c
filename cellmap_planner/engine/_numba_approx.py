"""
Compiled (numba) kernels of the approximate builds and of their route walk.

Imported only when numba imports (:mod:`cellmap_planner.engine.approx`
falls back to numpy otherwise).  They compute exactly what the numpy builds
of :mod:`.approx` compute; the tests require identical databases.

Two objectives (:func:`stream_run`): the exact layers of the label-setting
sweep stream by (from ``MERGE_EPSILON`` on, covered labels merge into their
cell's last one: the apex sweep), and a label that arrives uncovered gets a
cover made from a neighbour's element.  Three or more (:func:`multi_run`): apex /
representative labels; pending candidates are *entries* of the slot of
their f1: every pending f1 is in ``(F, F + max step]`` for the layer ``F``
being settled, so ``R = max step / g + 1`` slots (``g`` the gcd of the step
lengths) hold them all, slot ``(f1 // g) % R``; a cell may have several
entries per slot, linked from ``tbl[cell, slot]``.

Kernels run in slices like the exact ones: they return when a buffer may be
too small for the next layer (nothing done) or to let the driver poll its
``watch`` (PAUSE).
"""

import numba
import numpy as np

from ._numba_kernels import _dominated, _insert, _move_block

DONE, GROW, PAUSE = 0, 1, 3
# Slots of the state vector: elements, and the sizes a GROW return asks for (entries of a
# slot, elements).
N_EL, NEED_E, NEED_EL = range(3)


@numba.njit(cache=True, nogil=True, inline='always')
def _le(r, a, num, den):
    """Return ``r <= (1 + num / den) a``."""
    return r * den <= a * (den + num)


@numba.njit(cache=True, nogil=True, inline='always')
def _next_layer(s_f1, s_n):
    """
    Return ``(slot, f1, size, most)`` of the least pending f1 layer (slot -1: none is left).

    ``size`` is the number of entries of that slot, ``most`` the largest of
    the other pending slots: the bound the layer's pushes are checked against.
    """
    f1 = -1
    k = -1
    for j in range(s_f1.shape[0]):
        if s_f1[j] >= 0 and (f1 < 0 or s_f1[j] < f1):
            f1 = s_f1[j]
            k = j
    if k < 0:
        return -1, f1, 0, 0
    most = 0
    for j in range(s_f1.shape[0]):
        if j != k and s_f1[j] >= 0 and s_n[j] > most:
            most = s_n[j]
    return k, f1, s_n[k], most


# Fields of the integer part of a multi-objective entry: cell (-1: dead), parent element,
# move, next entry of the same cell and slot (-1: last).
M_CELL, M_PAR, M_MV, M_NEXT = range(4)
GROW_FRONT = 2


@numba.njit(cache=True, nogil=True, inline='always')
def _front_dominated(pool, start, size, vec):
    """
    Return True when a front vector ``pool[start:start + size]`` is weakly below ``vec``.

    With two components the front is a staircase (component 0 ascending,
    component 1 descending): only the last vector with component 0 at most
    ``vec[0]`` can be below, found by binary search.
    """
    ncost = vec.shape[0]
    if size == 0:
        return False
    if ncost == 2:
        lo, hi = start, start + size
        while lo < hi:
            mid = (lo + hi) >> 1
            if pool[mid, 0] <= vec[0]:
                lo = mid + 1
            else:
                hi = mid
        return lo > start and pool[lo - 1, 1] <= vec[1]
    return _dominated(pool, start, size, vec)


@numba.njit(cache=True, nogil=True, inline='always')
def _front_insert(pool, f_start, f_size, f_cap, used, c, vec):
    """Add ``vec`` to the front of ``c``, dropping the vectors it weakly dominates."""
    ncost = vec.shape[0]
    s0, size = f_start[c], f_size[c]
    if ncost == 2:
        # The dominated vectors are the run from the first one with component 0 >= vec[0]
        # while component 1 >= vec[1]; vec goes where the run starts.
        lo, hi = s0, s0 + size
        while lo < hi:
            mid = (lo + hi) >> 1
            if pool[mid, 0] < vec[0]:
                lo = mid + 1
            else:
                hi = mid
        end = lo
        while end < s0 + size and pool[end, 1] >= vec[1]:
            end += 1
        gone = end - lo
        if gone == 0 and size == f_cap[c]:
            ns = _move_block(pool, f_start, f_cap, used, c, size)
            lo = ns + (lo - s0)
            end = ns + (end - s0)
            s0 = ns
        tail = s0 + size
        if gone == 0:
            for i in range(tail, lo, -1):
                pool[i, 0] = pool[i - 1, 0]
                pool[i, 1] = pool[i - 1, 1]
        elif gone > 1:
            for i in range(end, tail):
                pool[i - gone + 1, 0] = pool[i, 0]
                pool[i - gone + 1, 1] = pool[i, 1]
        pool[lo, 0] = vec[0]
        pool[lo, 1] = vec[1]
        f_size[c] = size + 1 - gone
        return
    _insert(pool, f_start, f_size, f_cap, used, c, vec)


@numba.njit(cache=True, nogil=True, inline='always')
def _entry_less(ent_a, ent_r, ent_i, k, e, f):
    """Return True when entry e of slot k sorts before entry f: (apex costs, r[1:], r[0], move)."""
    for a in range(ent_a.shape[2]):
        if ent_a[k, e, a] != ent_a[k, f, a]:
            return ent_a[k, e, a] < ent_a[k, f, a]
    for a in range(1, ent_r.shape[2]):
        if ent_r[k, e, a] != ent_r[k, f, a]:
            return ent_r[k, e, a] < ent_r[k, f, a]
    if ent_r[k, e, 0] != ent_r[k, f, 0]:
        return ent_r[k, e, 0] < ent_r[k, f, 0]
    return ent_i[k, e, M_MV] < ent_i[k, f, M_MV]


@numba.njit(cache=True, nogil=True, inline='always')
def _key_less(x, y):
    """Return True when vector x is before y in the order (f2, ..., f_last, f1)."""
    for k in range(1, x.shape[0]):
        if x[k] != y[k]:
            return x[k] < y[k]
    return x[0] < y[0]


@numba.njit(cache=True, nogil=True)
def _layer_order(ent_a, ent_r, ent_i, k, idx):
    """
    Return ``idx`` sorted by (cell, apex costs, r[1:], r[0], move) of the entries of slot k.

    One sort of a packed (cell, apex costs) key when it fits int64, else one
    stable sort per key; entries equal in that key (rare) are then ordered
    by the rest with an insertion sort.
    """
    n = idx.shape[0]
    ncost = ent_a.shape[2]
    if n == 0:
        return idx
    lo = np.empty(ncost, dtype=np.int64)
    hi = np.empty(ncost, dtype=np.int64)
    top = 0
    for a in range(ncost):
        lo[a] = ent_a[k, idx[0], a]
        hi[a] = lo[a]
    for i in range(n):
        e = idx[i]
        if ent_i[k, e, M_CELL] > top:
            top = ent_i[k, e, M_CELL]
        for a in range(ncost):
            v = ent_a[k, e, a]
            if v < lo[a]:
                lo[a] = v
            elif v > hi[a]:
                hi[a] = v
    span = float(top) + 1.0
    for a in range(ncost):
        span *= float(hi[a] - lo[a] + 1)
    keys = np.empty(n, dtype=np.int64)
    if span < 4.0e18:
        for i in range(n):
            e = idx[i]
            key = np.int64(ent_i[k, e, M_CELL])
            for a in range(ncost):
                key = key * (hi[a] - lo[a] + 1) + (ent_a[k, e, a] - lo[a])
            keys[i] = key
        order = np.argsort(keys)
        idx = idx[order]
        keys = keys[order]
    else:
        for a in range(ncost - 1, -1, -1):
            for i in range(n):
                keys[i] = ent_a[k, idx[i], a]
            idx = idx[np.argsort(keys, kind='mergesort')]
        for i in range(n):
            keys[i] = ent_i[k, idx[i], M_CELL]
        idx = idx[np.argsort(keys, kind='mergesort')]
        # Runs of equal (cell, apex costs): mark them by a key that changes between runs.
        run = 0
        for i in range(n):
            if i > 0:
                e, f = idx[i], idx[i - 1]
                same = ent_i[k, e, M_CELL] == ent_i[k, f, M_CELL]
                for a in range(ncost):
                    same = same and ent_a[k, e, a] == ent_a[k, f, a]
                if not same:
                    run += 1
            keys[i] = run
    # Within a run of equal keys: by (r[1:], r[0], move).
    i = 0
    while i < n:
        j = i + 1
        while j < n and keys[j] == keys[i]:
            j += 1
        for x in range(i + 1, j):
            z = idx[x]
            w = x - 1
            while w >= i and _entry_less(ent_a, ent_r, ent_i, k, z, idx[w]):
                idx[w + 1] = idx[w]
                w -= 1
            idx[w + 1] = z
        i = j
    return idx


@numba.njit(cache=True, nogil=True)
def multi_seed(goals, cost, offset, step, opp, g, receives, tbl, s_f1, s_n, ent_a, ent_r,
               ent_i):
    """Push the moves out of the goal cells (elements ``0 .. G - 1``, in order)."""
    nslot = s_f1.shape[0]
    ncost = cost.shape[0]
    for i in range(goals.shape[0]):
        c = goals[i]
        for d in range(8):
            p = c + offset[d]
            if not receives[p]:
                continue
            k = (step[d] // g) % nslot
            if s_f1[k] < 0:
                s_f1[k] = step[d]
                s_n[k] = 0
            j = s_n[k]
            s_n[k] = j + 1
            ent_r[k, j, 0] = step[d]
            for a in range(ncost):
                ent_a[k, j, a] = cost[a, c] + cost[a, p]
                ent_r[k, j, a + 1] = cost[a, c] + cost[a, p]
            ent_i[k, j, M_CELL] = p
            ent_i[k, j, M_PAR] = i
            ent_i[k, j, M_MV] = opp[d]
            ent_i[k, j, M_NEXT] = tbl[p, k]
            tbl[p, k] = j


@numba.njit(cache=True, nogil=True)
def multi_run(st, num, den, cost, offset, step, opp, g, receives, tbl, s_f1, s_n, ent_a,
              ent_r, ent_i, fr_pool, fr_start, fr_size, fr_cap, fr_used, ef_pool, ef_start,
              ef_size, ef_cap, ef_used, scratch, el_cell, el_vec, el_par, el_mv, el_head,
              el_older, pause):
    """
    Settle layers of three or more objectives until done, a pool is full or ``pause`` elements.

    Entries of a slot are ``ent_a`` (apex costs), ``ent_r`` (representative) and
    ``ent_i`` (fields ``M_*``); ``tbl[cell, slot]`` is the first entry of a cell
    in a slot, the others follow through ``M_NEXT``.  The front of apex costs of
    cell ``c`` is ``fr_pool[fr_start[c]:fr_start[c] + fr_size[c]]``; ``ef_*`` is
    the front of the cost parts of its elements, which tells when an element
    weakly below a representative can exist (only then are they searched).
    """
    nslot = s_f1.shape[0]
    ncost = cost.shape[0]
    nobj = ncost + 1
    n_el = st[N_EL]
    stop = n_el + pause
    cap = ent_a.shape[1]
    elcap = el_cell.shape[0]
    code = DONE
    po = np.empty(nslot, dtype=np.int64)
    ks = np.empty(8, dtype=np.int64)
    la = np.empty(ncost, dtype=np.int64)
    lr = np.empty(nobj, dtype=np.int64)
    ma = np.empty(nobj, dtype=np.int64)
    na = np.empty(ncost, dtype=np.int64)
    va = np.empty(ncost, dtype=np.int64)
    vr = np.empty(nobj, dtype=np.int64)
    vb = np.empty(nobj, dtype=np.int64)
    while True:
        k, f1, m, most = _next_layer(s_f1, s_n)
        if k < 0:
            break
        if most + 8 * m > cap or n_el + m > elcap:
            st[NEED_E] = most + 8 * m
            st[NEED_EL] = n_el + m
            code = GROW
            break
        # Front rows the layer may take: a cell given j vectors may double its block
        # until it holds size + j, at most 4 (cap + j) + 8 new rows.
        need = fr_used[0]
        for i in range(m):
            c = ent_i[k, i, M_CELL]
            if c >= 0:
                scratch[c] += 1
        for i in range(m):
            c = ent_i[k, i, M_CELL]
            if c >= 0 and scratch[c] > 0:
                need += 4 * (fr_cap[c] + scratch[c]) + 8
                scratch[c] = 0
        if need > fr_pool.shape[0] or need - fr_used[0] + ef_used[0] > ef_pool.shape[0]:
            st[NEED_E] = need
            st[NEED_EL] = need - fr_used[0] + ef_used[0]
            code = GROW_FRONT
            break
        # The live entries of the layer, in (cell, apex costs, r[1:], r[0], move) order.
        idx = np.empty(m, dtype=np.int64)
        n = 0
        for i in range(m):
            c = ent_i[k, i, M_CELL]
            if c < 0:
                continue
            tbl[c, k] = -1
            for a in range(ncost):
                va[a] = ent_a[k, i, a]
            if not _front_dominated(fr_pool, fr_start[c], fr_size[c], va):
                idx[n] = i
                n += 1
        idx = _layer_order(ent_a, ent_r, ent_i, k, idx[:n])
        # The other pending slots, by increasing f1: the order of the pulls.
        npo = 0
        for j in range(nslot):
            if j != k and s_f1[j] >= 0:
                x = npo
                while x > 0 and s_f1[po[x - 1]] > s_f1[j]:
                    po[x] = po[x - 1]
                    x -= 1
                po[x] = j
                npo += 1
        # Labels of the layer: cell, apex costs, representative, parent, move, element.
        lab_c = np.empty(n, dtype=np.int64)
        lab_a = np.empty((n, ncost), dtype=np.int64)
        lab_r = np.empty((n, nobj), dtype=np.int64)
        lab_p = np.empty(n, dtype=np.int64)
        lab_m = np.empty(n, dtype=np.int64)
        lab_e = np.empty(n, dtype=np.int64)
        nl = 0
        pend = np.empty(16, dtype=np.int64)
        i = 0
        while i < n:
            c = ent_i[k, idx[i], M_CELL]
            first = nl
            e = idx[i]
            for a in range(ncost):
                la[a] = ent_a[k, e, a]
            for a in range(nobj):
                lr[a] = ent_r[k, e, a]
            lpar, lmv = ent_i[k, e, M_PAR], ent_i[k, e, M_MV]
            i += 1
            while i < n and ent_i[k, idx[i], M_CELL] == c:
                e = idx[i]
                i += 1
                drop = True
                for a in range(ncost):
                    if la[a] > ent_a[k, e, a]:
                        drop = False
                        break
                if not drop:
                    for x in range(first, nl):
                        below = True
                        for a in range(ncost):
                            if lab_a[x, a] > ent_a[k, e, a]:
                                below = False
                                break
                        if below:
                            drop = True
                            break
                if drop:
                    continue
                # Merge with the running label when a representative allows it.
                ma[0] = f1
                for a in range(ncost):
                    ma[a + 1] = min(la[a], ent_a[k, e, a])
                mine = True
                theirs = True
                for a in range(nobj):
                    if not _le(lr[a], ma[a], num, den):
                        mine = False
                    if not _le(ent_r[k, e, a], ma[a], num, den):
                        theirs = False
                if mine or theirs:
                    for a in range(ncost):
                        la[a] = ma[a + 1]
                    for a in range(nobj):
                        vr[a] = ent_r[k, e, a]
                    if theirs and (_key_less(vr, lr) or not mine):
                        for a in range(nobj):
                            lr[a] = ent_r[k, e, a]
                        lpar, lmv = ent_i[k, e, M_PAR], ent_i[k, e, M_MV]
                    continue
                lab_c[nl] = c
                lab_a[nl] = la
                lab_r[nl] = lr
                lab_p[nl] = lpar
                lab_m[nl] = lmv
                nl += 1
                for a in range(ncost):
                    la[a] = ent_a[k, e, a]
                for a in range(nobj):
                    lr[a] = ent_r[k, e, a]
                lpar, lmv = ent_i[k, e, M_PAR], ent_i[k, e, M_MV]
            # The running label pulls the entries pending at c, slot by slot.
            for x in range(npo):
                kk = po[x]
                q = tbl[c, kk]
                if q < 0:
                    continue
                np_ = 0
                while q >= 0:
                    if np_ == pend.shape[0]:
                        bigger = np.empty(2 * np_, dtype=np.int64)
                        bigger[:np_] = pend
                        pend = bigger
                    pend[np_] = q
                    np_ += 1
                    q = ent_i[kk, q, M_NEXT]
                for y in range(1, np_):
                    z = pend[y]
                    w = y - 1
                    while w >= 0 and _entry_less(ent_a, ent_r, ent_i, kk, z, pend[w]):
                        pend[w + 1] = pend[w]
                        w -= 1
                    pend[w + 1] = z
                head = -1
                for y in range(np_ - 1, -1, -1):
                    q = pend[y]
                    ent_i[kk, q, M_NEXT] = -2    # not decided yet
                for y in range(np_):
                    q = pend[y]
                    dom = True
                    for a in range(ncost):
                        if la[a] > ent_a[kk, q, a]:
                            dom = False
                            break
                    gone = dom
                    if not dom:
                        ma[0] = f1
                        for a in range(ncost):
                            ma[a + 1] = min(la[a], ent_a[kk, q, a])
                        mine = True
                        theirs = True
                        for a in range(nobj):
                            if not _le(lr[a], ma[a], num, den):
                                mine = False
                            if not _le(ent_r[kk, q, a], ma[a], num, den):
                                theirs = False
                        if mine or theirs:
                            gone = True
                            for a in range(ncost):
                                la[a] = ma[a + 1]
                            for a in range(nobj):
                                vr[a] = ent_r[kk, q, a]
                            if theirs and (_key_less(vr, lr) or not mine):
                                for a in range(nobj):
                                    lr[a] = ent_r[kk, q, a]
                                lpar, lmv = ent_i[kk, q, M_PAR], ent_i[kk, q, M_MV]
                    if gone:
                        ent_i[kk, q, M_CELL] = -1
                # Relink the entries that stay.
                for y in range(np_ - 1, -1, -1):
                    q = pend[y]
                    if ent_i[kk, q, M_CELL] >= 0:
                        ent_i[kk, q, M_NEXT] = head
                        head = q
                tbl[c, kk] = head
            lab_c[nl] = c
            lab_a[nl] = la
            lab_r[nl] = lr
            lab_p[nl] = lpar
            lab_m[nl] = lmv
            nl += 1
            # Settle the labels of c in order: reuse an element, else add one.
            for x in range(first, nl):
                best = -1
                for a in range(ncost):
                    va[a] = lab_r[x, a + 1]
                if _front_dominated(ef_pool, ef_start[c], ef_size[c], va):
                    y = el_head[c]
                    while y >= 0:
                        below = True
                        for a in range(nobj):
                            vr[a] = el_vec[a, y]
                            if vr[a] > lab_r[x, a]:
                                below = False
                        if below and best >= 0:
                            for a in range(nobj):
                                vb[a] = el_vec[a, best]
                            below = _key_less(vr, vb)
                        if below:
                            best = y
                        y = el_older[y]
                if best < 0:
                    best = n_el
                    el_cell[best] = c
                    for a in range(nobj):
                        el_vec[a, best] = lab_r[x, a]
                    el_par[best] = lab_p[x]
                    el_mv[best] = lab_m[x]
                    el_older[best] = el_head[c]
                    el_head[c] = best
                    n_el += 1
                    _front_insert(ef_pool, ef_start, ef_size, ef_cap, ef_used, c, va)
                lab_e[x] = best
                for a in range(ncost):
                    va[a] = lab_a[x, a]
                _front_insert(fr_pool, fr_start, fr_size, fr_cap, fr_used, c, va)
        # Expand every label of the layer (pruned against the updated fronts).
        for d in range(8):
            ks[d] = ((f1 + step[d]) // g) % nslot
        for x in range(nl):
            c = lab_c[x]
            y = lab_e[x]
            for d in range(8):
                p = c + offset[d]
                if not receives[p]:
                    continue
                for a in range(ncost):
                    na[a] = lab_a[x, a] + cost[a, p]
                if _front_dominated(fr_pool, fr_start[p], fr_size[p], na):
                    continue
                kk = ks[d]
                if s_f1[kk] < 0:
                    s_f1[kk] = f1 + step[d]
                    s_n[kk] = 0
                j = s_n[kk]
                s_n[kk] = j + 1
                for a in range(ncost):
                    ent_a[kk, j, a] = na[a]
                    ent_r[kk, j, a + 1] = el_vec[a + 1, y] + cost[a, p]
                ent_r[kk, j, 0] = el_vec[0, y] + step[d]
                ent_i[kk, j, M_CELL] = p
                ent_i[kk, j, M_PAR] = y
                ent_i[kk, j, M_MV] = opp[d]
                ent_i[kk, j, M_NEXT] = tbl[p, kk]
                tbl[p, kk] = j
        s_n[k] = 0
        s_f1[k] = -1
        if n_el >= stop:
            code = PAUSE
            break
    st[N_EL] = n_el
    return code


@numba.njit(cache=True, nogil=True, inline='always')
def _lex_greater(vec, e, f):
    """Return True when vector ``vec[:, e]`` sorts after ``vec[:, f]``."""
    for k in range(vec.shape[0]):
        a, b = vec[k, e], vec[k, f]
        if a != b:
            return a > b
    return False


@numba.njit(cache=True, nogil=True)
def _sort_segment(vec, ids, a, b):
    """Sort ``ids[a:b]`` by their vectors, lexicographically (in place)."""
    if b - a <= 48:
        # Elements of a cell come nearly sorted (by apex f1): insertion sort.
        for i in range(a + 1, b):
            x = ids[i]
            j = i - 1
            while j >= a and _lex_greater(vec, ids[j], x):
                ids[j + 1] = ids[j]
                j -= 1
            ids[j + 1] = x
        return
    order = ids[a:b].copy()
    keys = np.empty(b - a, dtype=np.int64)
    for k in range(vec.shape[0] - 1, -1, -1):
        for i in range(b - a):
            keys[i] = vec[k, order[i]]
        order = order[np.argsort(keys, kind='mergesort')]
    ids[a:b] = order


@numba.njit(cache=True, nogil=True, inline='always')
def _stair_add(stair, ns, v):
    """Add the 2-vector ``v`` (not dominated) to the staircase ``stair[:ns]``; return its size."""
    lo, hi = 0, ns
    while lo < hi:
        mid = (lo + hi) >> 1
        if stair[mid, 0] < v[0]:
            lo = mid + 1
        else:
            hi = mid
    end = lo
    while end < ns and stair[end, 1] >= v[1]:
        end += 1
    gone = end - lo
    if gone == 0:
        for i in range(ns, lo, -1):
            stair[i, 0] = stair[i - 1, 0]
            stair[i, 1] = stair[i - 1, 1]
    elif gone > 1:
        for i in range(end, ns):
            stair[i - gone + 1, 0] = stair[i, 0]
            stair[i - gone + 1, 1] = stair[i, 1]
    stair[lo, 0] = v[0]
    stair[lo, 1] = v[1]
    return ns + 1 - gone


@numba.njit(cache=True, nogil=True)
def finish(n, el_cell, el_vec, el_par, el_mv, flat_of_padded, ncell, proto):
    """
    Return ``(offsets, columns, visible, moves)``: the stored elements by flat cell.

    Visible: the elements of a cell not weakly dominated by an earlier one in
    lexicographic order (the non-dominated ones; vectors of a cell are
    distinct); stored: the visible ones and every element on their paths,
    sorted lexicographically per cell.  ``columns`` has the dtype of ``proto``.
    """
    nobj = el_vec.shape[0]
    start = np.zeros(ncell + 1, dtype=np.int64)
    for e in range(n):
        start[flat_of_padded[el_cell[e]] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    by_cell = np.empty(n, dtype=np.int64)
    for e in range(n):
        c = flat_of_padded[el_cell[e]]
        by_cell[fill[c]] = e
        fill[c] += 1
    visible = np.zeros(n, dtype=np.bool_)
    stair = np.empty((16, 2), dtype=el_vec.dtype)
    for c in range(ncell):
        a, b = start[c], start[c + 1]
        if b == a:
            continue
        _sort_segment(el_vec, by_cell, a, b)
        if nobj == 2:
            low = el_vec[1, by_cell[a]] + 1
            for i in range(a, b):
                e = by_cell[i]
                if el_vec[1, e] < low:
                    visible[e] = True
                    low = el_vec[1, e]
            continue
        if nobj == 3:
            # In lexicographic order an element is dominated exactly when the cost parts
            # of an earlier visible one are weakly below its own: a staircase of them.
            if stair.shape[0] < b - a:
                stair = np.empty((2 * (b - a), 2), dtype=el_vec.dtype)
            ns = 0
            for i in range(a, b):
                e = by_cell[i]
                v = el_vec[1:, e]
                if _front_dominated(stair, 0, ns, v):
                    continue
                visible[e] = True
                ns = _stair_add(stair, ns, v)
            continue
        for i in range(a, b):
            e = by_cell[i]
            ok = True
            for j in range(a, i):
                f = by_cell[j]
                if not visible[f]:
                    continue
                below = True
                for k in range(nobj):
                    if el_vec[k, f] > el_vec[k, e]:
                        below = False
                        break
                if below:
                    ok = False
                    break
            visible[e] = ok
    stored = visible.copy()
    for e in range(n - 1, -1, -1):
        if stored[e] and el_par[e] >= 0:
            stored[el_par[e]] = True
    offsets = np.zeros(ncell + 1, dtype=np.int64)
    m = 0
    for c in range(ncell):
        for i in range(start[c], start[c + 1]):
            if stored[by_cell[i]]:
                m += 1
        offsets[c + 1] = m
    columns = np.empty((nobj, m), dtype=proto.dtype)
    vis = np.empty(m, dtype=np.bool_)
    moves = np.empty(m, dtype=np.uint8)
    m = 0
    for i in range(n):
        e = by_cell[i]
        if stored[e]:
            for k in range(nobj):
                columns[k, m] = el_vec[k, e]
            vis[m] = visible[e]
            moves[m] = el_mv[e]
            m += 1
    return offsets, columns, vis, moves


@numba.njit(cache=True, nogil=True)
def _find(columns, lo, hi, target):
    """Return the index of vector ``target`` in ``columns[:, lo:hi]`` (sorted), or -1."""
    nobj = columns.shape[0]
    end = hi
    while lo < hi:
        mid = (lo + hi) >> 1
        less = False
        for k in range(nobj):
            a = columns[k, mid]
            if a != target[k]:
                less = a < target[k]
                break
        if less:
            lo = mid + 1
        else:
            hi = mid
    if lo >= end:
        return -1
    for k in range(nobj):
        if columns[k, lo] != target[k]:
            return -1
    return lo


@numba.njit(cache=True, nogil=True)
def walk(offsets, columns, moves, cost, offset, step, flat_of_padded, ids, cells, goal_move):
    """
    Walk the route of each stored element ``ids`` (at padded ``cells``).

    Return ``(path, ends)``: padded cells of every route, one after the
    other, and where each ends; ``ends[0] = -1`` when an element is missing.
    """
    nobj = columns.shape[0]
    target = np.empty(nobj, dtype=np.int64)
    total = 0
    out = np.empty(1024, dtype=np.int64)
    ends = np.empty(ids.shape[0], dtype=np.int64)
    for r in range(ids.shape[0]):
        cur = ids[r]
        c = cells[r]
        while True:
            if total == out.shape[0]:
                bigger = np.empty(2 * total, dtype=np.int64)
                bigger[:total] = out
                out = bigger
            out[total] = c
            total += 1
            mv = moves[cur]
            if mv == goal_move:
                break
            target[0] = columns[0, cur] - step[mv]
            for k in range(1, nobj):
                target[k] = columns[k, cur] - cost[k - 1, c]
            c = c + offset[mv]
            f = flat_of_padded[c]
            cur = _find(columns, offsets[f], offsets[f + 1], target)
            if cur < 0:
                ends[0] = -1
                return out[:total], ends
        ends[r] = total
    return out[:total], ends


# ---------------------------------------------------------------------------- stream build

# Return codes of the stream build beyond DONE, GROW (the elements) and PAUSE.
GROW_RING, GROW_LAYERS = 4, 5
# Slots of its state vector: elements, the size a GROW return asks for, layers run, layers
# recorded, the oldest ring entry still needed, labels swept; then, per step length,
# the first recorded layer that step has not moved yet.
SB_EL, SB_NEED, SB_LID, SB_NL, SB_OLD, SB_LABELS, SB_H0 = range(7)
# Columns of a cell's row: cost, least (apex) f2 of its labels so far (-1 where it never
# receives one), the layer that last touched it, f2 of its newest element.
C_COST, C_G2, C_STAMP, C_EV2 = range(4)
# Columns of a cell's element row: f1 of its newest element, the layer (f1) it was made in.
E_V1, E_MADE = range(2)


# Bits of a pass of the radix sort of a layer's cells.
RADIX = 11


@numba.njit(cache=True, nogil=True, inline='always')
def _radix_sort(cells, n, spare, count, passes):
    """Sort ``cells[:n]`` (non-negative) in ``passes`` passes of ``RADIX`` bits."""
    if n < 64 or passes == 0:
        return
    mask = (1 << RADIX) - 1
    for k in range(passes):
        shift = RADIX * k
        count[:] = 0
        for i in range(n):
            count[((cells[i] >> shift) & mask) + 1] += 1
        for b in range(mask + 1):
            count[b + 1] += count[b]
        for i in range(n):
            b = (cells[i] >> shift) & mask
            spare[count[b]] = cells[i]
            count[b] += 1
        for i in range(n):
            cells[i] = spare[i]


@numba.njit(cache=True, nogil=True)
def stream_run(st, num, den, info, einf, ehead, lpos, lf1, offset, step, qstep, qmoves, nqm,
               layer_f1, layer_end, r_cell, r_f2, touched, spare, el_cell, el_vec, el_par,
               el_mv, el_older, el_vprev, el_vis, el_stop, lab_stop, passes, window):
    """
    Sweep the two-objective layers; give every label that arrives uncovered a cover.

    Layers are settled in increasing f1 as in the exact build: the exact labels
    of layer ``F`` are the cells whose least ``f2`` over the moves from the
    layers ``F - step`` improves.  A label ``(F, v2)`` of cell ``p`` is covered
    when the newest element ``u`` of ``p`` has ``u2 <= (1 + e) v2`` (its
    ``u1 <= (1 + e) F`` holds by construction); otherwise ``p`` gets a new
    element ``y + (step, cost(p))``: over the neighbours ``m``, the element
    ``y`` of ``m`` made before this layer with ``y1 + step <= (1 + e) F`` and
    the least ``(f2, f1, move)`` after the move.

    With ``window > 0`` (the least step; 0: the exact sweep) a covered label
    of layer ``F`` whose cell's last label (at ring index ``lpos[p]``, layer
    ``lf1[p]``) is of a layer after ``F - window`` is merged into it:
    that label, not read by any layer yet, takes the lower apex f2 and the
    sweep goes on without this one (the apex sweep of the module docstring).

    The elements of a cell have strictly decreasing f2 in the order they are
    made; ``el_vprev`` links each to the previous one not dominated when it was
    made (the visible ones form a staircase), ``el_older`` to the previous one.
    With ``passes > 0`` each layer's cells are sorted (radix passes of
    ``RADIX`` bits; ``spare``: room for them), so that the sweeps of the
    layers after it walk the cell rows in memory order (maps whose rows do
    not fit the caches).
    Returns GROW (``el_*`` too small for the next layer), GROW_RING,
    GROW_LAYERS (``st[SB_NEED]`` entries), PAUSE (``el_stop`` elements or
    ``lab_stop`` exact labels reached) or DONE.
    """
    nq = qstep.shape[0]
    rmask = r_cell.shape[0] - 1
    elcap = el_cell.shape[0]
    n_el = st[SB_EL]
    count = np.empty((1 << RADIX) + 1, dtype=np.int64)
    while True:
        nl = st[SB_NL]
        f1 = -1
        for q in range(nq):
            h = st[SB_H0 + q]
            if h < nl:
                f = layer_f1[h] + qstep[q]
                if f1 < 0 or f < f1:
                    f1 = f
        if f1 < 0:
            st[SB_EL] = n_el
            return DONE
        tail = layer_end[nl - 1]
        oldest = tail
        sources = 0
        for q in range(nq):
            h = st[SB_H0 + q]
            if h < nl:
                start = layer_end[h - 1] if h > 0 else 0
                oldest = min(oldest, start)
                if layer_f1[h] + qstep[q] == f1:
                    sources += layer_end[h] - start
        # A layer holds at most one label per cell and eight per source label.
        most = min(touched.shape[0], 8 * sources)
        code = DONE
        if tail - oldest + most > rmask + 1:
            st[SB_NEED] = tail - oldest + most
            st[SB_OLD] = oldest
            code = GROW_RING
        elif n_el + most > elcap:
            st[SB_NEED] = n_el + most
            code = GROW
        elif nl + 1 >= layer_f1.shape[0]:
            code = GROW_LAYERS
        elif n_el >= el_stop or st[SB_LABELS] >= lab_stop:
            code = PAUSE
        if code != DONE:
            st[SB_EL] = n_el
            return code
        lid = st[SB_LID] + 1
        st[SB_LID] = lid
        # Pass 1: the least f2 each cell receives from the source layers.
        nt = 0
        for q in range(nq):
            h = st[SB_H0 + q]
            if h >= nl or layer_f1[h] + qstep[q] != f1:
                continue
            lo = layer_end[h - 1] if h > 0 else 0
            for i in range(lo, layer_end[h]):
                c = r_cell[i & rmask]
                v = r_f2[i & rmask]
                for j in range(nqm[q]):
                    p = c + qmoves[q, j]
                    nv = v + info[p, C_COST]
                    if nv < info[p, C_G2]:
                        info[p, C_G2] = nv
                        if info[p, C_STAMP] != lid:
                            info[p, C_STAMP] = lid
                            touched[nt] = p
                            nt += 1
            st[SB_H0 + q] = h + 1
        _radix_sort(touched, nt, spare, count, passes)
        # Pass 2: settle the layer's exact labels; cover those that arrive uncovered.
        lim = f1 * (den + num)
        t = tail
        for jt in range(nt):
            p = touched[jt]
            v2 = info[p, C_G2]
            covered = info[p, C_EV2] * den <= v2 * (den + num)
            if window > 0:
                if covered and f1 - lf1[p] < window:
                    r_f2[lpos[p] & rmask] = v2
                    continue
                lpos[p] = t
                lf1[p] = f1
            x = t & rmask
            r_cell[x] = p
            r_f2[x] = v2
            t += 1
            if covered:
                continue
            cp = info[p, C_COST]
            bu2 = -1
            bu1 = 0
            bd = 0
            by = -1
            for d in range(8):
                m = p + offset[d]
                y = ehead[m]
                if y < 0:
                    continue
                s = step[d]
                if einf[m, E_MADE] < f1:
                    if (einf[m, E_V1] + s) * den <= lim:
                        u2 = info[m, C_EV2] + cp
                        u1 = einf[m, E_V1] + s
                        if bu2 < 0 or u2 < bu2 or (u2 == bu2 and u1 < bu1):
                            bu2, bu1, bd, by = u2, u1, d, y
                        continue
                    y = el_vprev[y]
                else:
                    y = el_older[y]
                # The staircase of m before this layer, from its newest element down.
                while y >= 0:
                    if (el_vec[0, y] + s) * den <= lim:
                        u2 = el_vec[1, y] + cp
                        u1 = el_vec[0, y] + s
                        if bu2 < 0 or u2 < bu2 or (u2 == bu2 and u1 < bu1):
                            bu2, bu1, bd, by = u2, u1, d, y
                        break
                    y = el_vprev[y]
            e = n_el
            n_el += 1
            el_cell[e] = p
            el_vec[0, e] = bu1
            el_vec[1, e] = bu2
            el_par[e] = by
            el_mv[e] = bd
            el_vis[e] = True
            z = ehead[p]
            el_older[e] = z
            while z >= 0 and el_vec[0, z] >= bu1:
                el_vis[z] = False
                z = el_vprev[z]
            el_vprev[e] = z
            ehead[p] = e
            info[p, C_EV2] = bu2
            einf[p, E_V1] = bu1
            einf[p, E_MADE] = f1
        st[SB_LABELS] += t - tail
        if t > tail:
            layer_f1[nl] = f1
            layer_end[nl] = t
            st[SB_NL] = nl + 1


@numba.njit(cache=True, nogil=True)
def stream_finish(n, el_cell, el_vec, el_par, el_mv, el_vis, flat_of_padded, ncell, proto):
    """
    Return ``(offsets, columns, visible, moves)``: the stored elements by flat cell.

    Stored: the visible elements and every element on their routes (parents
    are made before their children); per cell sorted lexicographically.  The
    visible ones of a cell come in the order they were made with f1
    increasing; a cell that also stores a support element is sorted again.
    """
    stored = el_vis[:n].copy()
    for e in range(n - 1, -1, -1):
        if stored[e] and el_par[e] >= 0:
            stored[el_par[e]] = True
    offsets = np.zeros(ncell + 1, dtype=np.int64)
    for e in range(n):
        if stored[e]:
            offsets[flat_of_padded[el_cell[e]] + 1] += 1
    for c in range(ncell):
        offsets[c + 1] += offsets[c]
    m = offsets[ncell]
    fill = offsets[:-1].copy()
    columns = np.empty((2, m), dtype=proto.dtype)
    vis = np.empty(m, dtype=np.bool_)
    moves = np.empty(m, dtype=np.uint8)
    mixed = np.zeros(ncell, dtype=np.bool_)
    for e in range(n):
        if not stored[e]:
            continue
        c = flat_of_padded[el_cell[e]]
        i = fill[c]
        fill[c] = i + 1
        columns[0, i] = el_vec[0, e]
        columns[1, i] = el_vec[1, e]
        vis[i] = el_vis[e]
        moves[i] = el_mv[e]
        if not el_vis[e]:
            mixed[c] = True
    for c in range(ncell):
        if not mixed[c]:
            continue
        for i in range(offsets[c] + 1, offsets[c + 1]):
            a, b, v, mv = columns[0, i], columns[1, i], vis[i], moves[i]
            j = i - 1
            while j >= offsets[c] and (columns[0, j] > a or (columns[0, j] == a
                                                             and columns[1, j] > b)):
                columns[0, j + 1] = columns[0, j]
                columns[1, j + 1] = columns[1, j]
                vis[j + 1] = vis[j]
                moves[j + 1] = moves[j]
                j -= 1
            columns[0, j + 1] = a
            columns[1, j + 1] = b
            vis[j + 1] = v
            moves[j + 1] = mv
    return offsets, columns, vis, moves
