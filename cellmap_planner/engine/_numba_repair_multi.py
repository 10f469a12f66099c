"""
Compiled (numba) kernels of the multi-objective repair (:mod:`.repair`: the method, its proof).

Three or more objectives: the walk of :mod:`._numba_repair` with a run of
labels per cell and f1 (cost vectors, lexicographic) instead of one label,
and a truncated front (the least cost vectors of the labels below f1, kept
sorted) instead of the least cost component.  Rows of ``mi`` (sixteen
int64, zero until the repair reaches the cell) hold the cursor (M_OCUR,
M_OHI, M_WSINCE), the latest diff (M_LAST), the flags and layer stamp
(M_FLAGS), the old run at the layer being settled (M_OLO, M_ON), the new
front and the old one as blocks of ``pool`` (start, size, capacity: M_FN*,
M_FO*) and the layer's list of candidates (M_CHEAD, rows of ``cand``).  An
active cell leaves when its new front is its old one again; a watched cell
keeps its old front up to date once it has one (F_HASFO; built from its old
labels below f1 when it is first activated).  Buffers grow inside the
kernel: it returns them.
"""

import numba
import numpy as np

from ._numba_kernels import first_at
from ._numba_repair import (activation_list, ADDED, close_layer, copy_cells, D_CELL, D_NEXT,
                            DN_FREE, DN_NFREE, DN_USED, DONE, E_CELL, E_NEXT, E_SINCE, EV_FREE,
                            EV_NFREE, EV_USED, F_ACT, F_CHG, F_LISTED, F_REC, F_WATCH, IDX, INF,
                            layer_demand, LID, LOW_BITS, N_ACT, N_DEFER, N_STEP, N_WINDOW, NACT,
                            NDIF, NL, NSEED, NSRC, PAUSE, pool_give, pool_take, REMOVED, SETTLED,
                            SRC_KEEP, STATE_SLOTS, TOP, TST_SHIFT, walk_over, WORK)

# Slots of its state vector beyond the two-objective kernel's: pool rows used, candidates of
# the layer, rows of the diffs' runs.
POOL_USED, NCAND, NDVEC = 31, 32, 33
assert NDVEC < STATE_SLOTS

# Columns of a cell's row (see the module docstring), and the flag of a kept old front.
(M_OCUR, M_OHI, M_WSINCE, M_LAST, M_FLAGS, M_OLO, M_ON, M_FNS, M_FNN, M_FNC, M_FOS, M_FON,
 M_FOC, M_CHEAD) = range(14)
M_WIDTH = 16
F_HASFO = 64


@numba.njit(cache=True, nogil=True)
def _grown_rows(a, need):
    """Return ``a`` (rows, ...) with room for ``need`` rows or more, its rows kept."""
    size = a.shape[0]
    while size < need:
        size = max(16, 2 * size)
    if size == a.shape[0]:
        return a
    b = np.empty((size,) + a.shape[1:], dtype=a.dtype)
    b[:a.shape[0]] = a
    return b


@numba.njit(cache=True, nogil=True)
def _grown_ring(a, start, end, need):
    """Return the ring ``a`` (power-of-two rows) with room for ``need`` live rows."""
    size = a.shape[0]
    while size < need:
        size *= 2
    if size == a.shape[0]:
        return a
    b = np.empty((size,) + a.shape[1:], dtype=a.dtype)
    for k in range(start, end):
        b[k & (size - 1)] = a[k & (a.shape[0] - 1)]
    return b


@numba.njit(cache=True, nogil=True)
def _grown_vector(a, need, fill):
    """Return the 1-d ``a`` with ``need`` entries or more (new ones ``fill``)."""
    if need <= a.shape[0]:
        return a
    size = a.shape[0]
    while size < need:
        size = max(16, 2 * size)
    b = np.full(size, fill, dtype=a.dtype)
    b[:a.shape[0]] = a
    return b


@numba.njit(cache=True, nogil=True)
def multi_repair(st, g, qstep, qof, off, step, cost, rec, flat, oo, oc, mi, seeds, seed_vec,
                 lay_of, lay_f1, lay_src, lay_dif, src, dif_cell, dif_f1, dif_start, dif_len,
                 dif_oldn, dif_prev, dvec, ehead, ecnt, ev, dhead, dn, cand, pool, alist,
                 touched, pack, pause):
    """
    Repair a database of three or more objectives until done or paused (see above).

    As :func:`bi_repair`, with runs: ``cost`` is (K, P); a source row of
    ``src`` is ``(cell, vector...)``; a diff is the new run of a cell at an
    f1 (``dvec[dif_start : dif_start + dif_len]``, possibly empty) and the
    length of its old one; ``dn`` rows are ``(next, cell, vector...)``;
    ``seed_vec`` the new cost vector of a seed that is a goal (its label at
    f1 = 0; ``-1`` rows for the others).  ``pack``: two cost components
    whose values fit 31 bits, so that a vector sorts as one int64 key and a
    front is a staircase merged in one pass (as the build's).  Returns
    ``(code, buffers...)``: the buffers it had to grow.
    """
    nq = qstep.shape[0]
    ncost = cost.shape[0]
    smax = qstep[nq - 1]
    wmax = smax // g
    stop = st[WORK] + pause
    moves_of = np.zeros(nq, dtype=np.int64)
    for d in range(8):
        moves_of[qof[d]] += 1
    vec = np.empty(ncost, dtype=np.int64)
    gather = np.empty((64, ncost), dtype=np.int64)
    keep_rows = np.empty((64, ncost), dtype=np.int64)
    keys = np.empty(64, dtype=np.int64)
    merged = np.empty((64, ncost), dtype=np.int64)
    code = DONE
    while True:
        idx = st[IDX]
        f1 = idx * g
        nl = st[NL]
        busy, acts = layer_demand(st, idx, g, qstep, moves_of, lay_of, lay_dif, ehead, dhead)
        if not busy:
            if walk_over(st, idx, wmax):
                break
            st[IDX] = idx + 1
            continue
        # Room for what the layer can need at most (everything grows here, in the kernel).
        alist = _grown_vector(alist, acts, 0)
        lay_of = _grown_vector(lay_of, idx + wmax + 2, -1)
        dhead = _grown_vector(dhead, idx + wmax + 2, -1)
        lay_f1 = _grown_vector(lay_f1, nl + 2, 0)
        lay_src = _grown_vector(lay_src, nl + 2, 0)
        lay_dif = _grown_vector(lay_dif, nl + 2, 0)
        lid = st[LID] + 1
        st[LID] = lid
        # A. The cells to activate.
        na = activation_list(st, idx, g, qstep, qof, off, rec, lay_of, lay_dif, dif_cell, mi,
                             M_FLAGS, seeds, alist)
        touched = _grown_vector(touched, st[NACT] + na, 0)
        ev = _grown_rows(ev, st[EV_USED] + 9 * na)
        nt = 0
        work = 0
        src_n, dif_n = st[NSRC], st[NDIF]
        for a in range(na):
            n = alist[a]
            seeded = idx == 0 and a < st[NSEED]
            receives = rec[n] != 0
            mi[n, M_FLAGS] = (mi[n, M_FLAGS] & ~F_LISTED) | F_ACT | (F_CHG if seeded else 0) \
                | (F_REC if receives else 0)
            st[NACT] += 1
            st[N_ACT] += 1
            work += 1
            goal_seed = seeded and seed_vec[a, 0] >= 0
            for dd in range(9):
                d = 8 - dd
                if d == 8:
                    m, s = n, 0
                elif not receives or goal_seed:
                    break
                else:
                    m, s = n - off[d], step[d]
                if (mi[m, M_FLAGS] & F_WATCH) == 0:
                    mi[m, M_FLAGS] = (mi[m, M_FLAGS] | F_WATCH) & ~F_HASFO
                    mi[m, M_WSINCE] = f1
                    ml = flat[m]
                    lo, hi = (oo[ml], oo[ml + 1]) if ml >= 0 else (0, 0)
                    b_lo = first_at(oc, lo, hi, f1)
                    mi[m, M_OCUR] = b_lo
                    mi[m, M_OHI] = hi
                    if b_lo < hi:
                        e = pool_take(st, ev, EV_USED, EV_FREE, EV_NFREE)
                        b = oc[0, b_lo] // g
                        ev[e, E_CELL] = m
                        ev[e, E_SINCE] = f1
                        ev[e, E_NEXT] = ehead[b]
                        ehead[b] = e
                        ecnt[b] += 1
                if d == 8:
                    if seeded:
                        # A seed's new front starts empty; a goal seed gets its one label.
                        mi[n, M_FNN] = 0
                        if goal_seed:
                            if st[DN_USED] + 1 > dn.shape[0]:
                                dn = _grown_rows(dn, st[DN_USED] + 1)
                            e = pool_take(st, dn, DN_USED, DN_FREE, DN_NFREE)
                            dn[e, D_CELL] = n
                            for c in range(ncost):
                                dn[e, 2 + c] = seed_vec[a, c]
                            dn[e, D_NEXT] = dhead[0]
                            dhead[0] = e
                        continue
                    # Its old front below f1: built from its old labels unless kept up to date.
                    if (mi[n, M_FLAGS] & F_HASFO) == 0:
                        mi[n, M_FON] = 0
                        fn_lo = oo[flat[n]]
                        nb = mi[n, M_OCUR] - fn_lo
                        work += nb
                        if pack and nb:
                            # Its least (c1, c2) below f1: sorted keys, then a staircase.
                            if keys.shape[0] < nb:
                                keys = _grown_vector(keys, nb, 0)
                            for i in range(nb):
                                keys[i] = (np.int64(oc[1, fn_lo + i]) << 32) | oc[2, fn_lo + i]
                            keys[:nb].sort()
                            if merged.shape[0] < nb:
                                merged = _grown_rows(merged, nb)
                            k, best = 0, INF
                            for i in range(nb):
                                c2 = keys[i] & 0xFFFFFFFF
                                if c2 < best:
                                    merged[k, 0] = keys[i] >> 32
                                    merged[k, 1] = c2
                                    k += 1
                                    best = c2
                            pool = _store_front(mi, n, M_FOS, pool, merged, k, st)
                        else:
                            for i in range(fn_lo, mi[n, M_OCUR]):
                                for c in range(ncost):
                                    vec[c] = oc[1 + c, i]
                                pool = _front_insert(mi, n, M_FOS, pool, vec, st)
                        mi[n, M_FLAGS] |= F_HASFO
                    # The new front starts as the old one.
                    size = mi[n, M_FON]
                    if mi[n, M_FNC] < size or mi[n, M_FNC] == 0:
                        cap = max(4, size)
                        if st[POOL_USED] + cap > pool.shape[0]:
                            pool = _grown_rows(pool, st[POOL_USED] + cap)
                        mi[n, M_FNS] = st[POOL_USED]
                        mi[n, M_FNC] = cap
                        st[POOL_USED] += cap
                    fs, os_ = mi[n, M_FNS], mi[n, M_FOS]
                    for i in range(size):
                        for c in range(ncost):
                            pool[fs + i, c] = pool[os_ + i, c]
                    mi[n, M_FNN] = size
                    continue
                if mi[m, M_WSINCE] <= f1 - s:
                    continue
                ml = flat[m]
                if ml < 0:
                    continue
                st[N_WINDOW] += 1
                # The new runs of m in the window: its old ones there, as its diffs replace
                # them (phase 0), then the diffs at an f1 where it had no labels (phase 1).
                mlo, mhi = oo[ml], oo[ml + 1]
                j = first_at(oc, mlo, mhi, f1 - s)
                k2 = mi[m, M_LAST] - 1
                phase = 0
                while True:
                    if phase == 0:
                        if j < mhi and oc[0, j] < f1:
                            t = oc[0, j]
                            r0 = j
                            while j < mhi and oc[0, j] == t:
                                j += 1
                            r1 = j
                            k = mi[m, M_LAST] - 1
                            while k >= 0 and dif_f1[k] > t:
                                k = dif_prev[k] - 1
                            from_diff = k >= 0 and dif_f1[k] == t
                        else:
                            phase = 1
                            continue
                    elif k2 >= 0 and dif_f1[k2] >= f1 - s:
                        t = dif_f1[k2]
                        k = k2
                        from_diff = dif_oldn[k2] == 0
                        k2 = dif_prev[k2] - 1
                        if not from_diff:
                            continue
                    else:
                        break
                    count = dif_len[k] if from_diff else r1 - r0
                    if st[DN_USED] + count > dn.shape[0]:
                        dn = _grown_rows(dn, st[DN_USED] + count)
                    for i in range(count):
                        e = pool_take(st, dn, DN_USED, DN_FREE, DN_NFREE)
                        b = (t + s) // g
                        dn[e, D_CELL] = n
                        for c in range(ncost):
                            dn[e, 2 + c] = (dvec[dif_start[k] + i, c] if from_diff
                                            else oc[1 + c, r0 + i]) + cost[c, n]
                        dn[e, D_NEXT] = dhead[b]
                        dhead[b] = e
                        st[N_DEFER] += 1
        # B. The cursor steps at f1: the old run of the cell there.
        if idx < ehead.shape[0]:
            e = ehead[idx]
            ehead[idx] = -1
            ecnt[idx] = 0
            while e >= 0:
                nxt_e = ev[e, E_NEXT]
                m = ev[e, E_CELL]
                fl = mi[m, M_FLAGS]
                keep = ev[e, E_SINCE] == mi[m, M_WSINCE] and (fl & F_WATCH) != 0
                if keep and (fl & F_ACT) == 0:
                    keep = False
                    for d in range(8):
                        if mi[m + off[d], M_FLAGS] & F_ACT:
                            keep = True
                            break
                    if not keep:
                        mi[m, M_FLAGS] = fl & ~(F_WATCH | F_HASFO)
                if keep:
                    work += 1
                    st[N_STEP] += 1
                    i0 = mi[m, M_OCUR]
                    i1 = i0
                    while i1 < mi[m, M_OHI] and oc[0, i1] == f1:
                        i1 += 1
                    work += i1 - i0 - 1
                    if fl & F_ACT:
                        if (fl >> TST_SHIFT) != lid:
                            mi[m, M_FLAGS] = (fl & LOW_BITS) | (lid << TST_SHIFT)
                            mi[m, M_CHEAD] = -1
                            touched[nt] = m
                            nt += 1
                        mi[m, M_OLO] = i0
                        mi[m, M_ON] = i1 - i0
                    else:
                        if src_n - st[SRC_KEEP] + i1 - i0 > src.shape[0]:
                            src = _grown_ring(src, st[SRC_KEEP], src_n,
                                              src_n - st[SRC_KEEP] + i1 - i0)
                        rmask = src.shape[0] - 1
                        for i in range(i0, i1):
                            p = src_n & rmask
                            src[p, 0] = m
                            for c in range(ncost):
                                src[p, 1 + c] = oc[1 + c, i]
                            src_n += 1
                    if mi[m, M_FLAGS] & F_HASFO:
                        if pack:
                            if gather.shape[0] < i1 - i0:
                                gather = _grown_rows(gather, i1 - i0)
                            for i in range(i0, i1):
                                gather[i - i0, 0] = oc[1, i]
                                gather[i - i0, 1] = oc[2, i]
                            if merged.shape[0] < mi[m, M_FON] + i1 - i0:
                                merged = _grown_rows(merged, mi[m, M_FON] + i1 - i0)
                            k = _merge_front2(pool, mi[m, M_FOS], mi[m, M_FON], gather, i1 - i0,
                                              merged)
                            pool = _store_front(mi, m, M_FOS, pool, merged, k, st)
                        else:
                            for i in range(i0, i1):
                                for c in range(ncost):
                                    vec[c] = oc[1 + c, i]
                                pool = _front_insert(mi, m, M_FOS, pool, vec, st)
                    mi[m, M_OCUR] = i1
                    keep = i1 < mi[m, M_OHI]
                    if keep:
                        b = oc[0, i1] // g
                        ev[e, E_NEXT] = ehead[b]
                        ehead[b] = e
                        ecnt[b] += 1
                if not keep:
                    pool_give(st, ev, e, EV_FREE, EV_NFREE)
                e = nxt_e
        # C. Candidates into the lists of the active cells: sources one step before, moved,
        #    then the deferred ones.
        for q in range(nq + 1):
            if q < nq:
                j = idx - qstep[q] // g
                if j < 0 or j >= lay_of.shape[0] or lay_of[j] < 0:
                    continue
                li = lay_of[j]
                k, k_end = lay_src[li - 1] if li > 0 else 0, lay_src[li]
                e = -1
            else:
                k, k_end = 0, 0
                e = dhead[idx] if idx < dhead.shape[0] else -1
                if idx < dhead.shape[0]:
                    dhead[idx] = -1
            rmask = src.shape[0] - 1
            while k < k_end or e >= 0:
                if k < k_end:
                    row = k & rmask
                    m = src[row, 0]
                    k += 1
                    moves = 8
                else:
                    row = e
                    m = dn[e, D_CELL]
                    moves = 1
                for d in range(moves):
                    if moves == 8:
                        if qof[d] != q:
                            continue
                        n = m + off[d]
                        if (mi[n, M_FLAGS] & (F_ACT | F_REC)) != F_ACT | F_REC:
                            continue
                    else:
                        n = m
                        if (mi[n, M_FLAGS] & F_ACT) == 0:
                            continue
                    fl = mi[n, M_FLAGS]
                    if (fl >> TST_SHIFT) != lid:
                        mi[n, M_FLAGS] = (fl & LOW_BITS) | (lid << TST_SHIFT)
                        mi[n, M_CHEAD] = -1
                        mi[n, M_ON] = 0
                        touched[nt] = n
                        nt += 1
                    if st[NCAND] >= cand.shape[0]:
                        cand = _grown_rows(cand, st[NCAND] + 1)
                    r = st[NCAND]
                    st[NCAND] = r + 1
                    cand[r, 0] = mi[n, M_CHEAD]
                    mi[n, M_CHEAD] = r
                    for c in range(ncost):
                        cand[r, 1 + c] = (src[row, 1 + c] + cost[c, n] if moves == 8
                                          else dn[row, 2 + c])
                if moves == 1:
                    nxt_e = dn[e, D_NEXT]
                    pool_give(st, dn, e, DN_FREE, DN_NFREE)
                    e = nxt_e
        # D. Settle: per touched cell, its candidates in lexicographic order, less those a
        #    vector of its new front or an earlier one weakly dominates; then the diff,
        #    the sources, the fronts and whether it leaves.
        for a in range(nt):
            n = touched[a]
            fl = mi[n, M_FLAGS]
            m_c = 0
            r = mi[n, M_CHEAD]
            while r >= 0:
                if m_c == gather.shape[0]:
                    gather = _grown_rows(gather, 2 * m_c)
                for c in range(ncost):
                    gather[m_c, c] = cand[r, 1 + c]
                m_c += 1
                r = cand[r, 0]
            work += m_c
            if keep_rows.shape[0] < m_c:
                keep_rows = _grown_rows(keep_rows, m_c)
            nk = 0
            fs, fsize = mi[n, M_FNS], mi[n, M_FNN]
            if pack:
                # Sorted keys, then the staircase against the front (the build's test).
                if keys.shape[0] < m_c:
                    keys = _grown_vector(keys, m_c, 0)
                for i in range(m_c):
                    keys[i] = (gather[i, 0] << 32) | gather[i, 1]
                keys[:m_c].sort()
                j, best = 0, INF
                for i in range(m_c):
                    c1, c2 = keys[i] >> 32, keys[i] & 0xFFFFFFFF
                    while j < fsize and pool[fs + j, 0] <= c1:
                        if pool[fs + j, 1] < best:
                            best = pool[fs + j, 1]
                        j += 1
                    if c2 < best:
                        keep_rows[nk, 0] = c1
                        keep_rows[nk, 1] = c2
                        nk += 1
                        best = c2
                m_c = 0
            # Insertion sort (the general case: a cell gets few candidates a layer).
            for i in range(1, m_c):
                for c in range(ncost):
                    vec[c] = gather[i, c]
                j = i - 1
                while j >= 0:
                    less = False
                    for c in range(ncost):
                        if vec[c] != gather[j, c]:
                            less = vec[c] < gather[j, c]
                            break
                    if not less:
                        break
                    for c in range(ncost):
                        gather[j + 1, c] = gather[j, c]
                    j -= 1
                for c in range(ncost):
                    gather[j + 1, c] = vec[c]
            for i in range(m_c):
                dominated = False
                for j in range(fsize):
                    dominated = True
                    for c in range(ncost):
                        if pool[fs + j, c] > gather[i, c]:
                            dominated = False
                            break
                    if dominated:
                        break
                if not dominated:
                    for j in range(nk):
                        dominated = True
                        for c in range(ncost):
                            if keep_rows[j, c] > gather[i, c]:
                                dominated = False
                                break
                        if dominated:
                            break
                if dominated:
                    continue
                for c in range(ncost):
                    keep_rows[nk, c] = gather[i, c]
                nk += 1
            # The diff: the new run against the old one.
            on = mi[n, M_ON] if (fl >> TST_SHIFT) == lid else 0
            same = nk == on
            if same:
                olo = mi[n, M_OLO]
                for i in range(nk):
                    for c in range(ncost):
                        if keep_rows[i, c] != oc[1 + c, olo + i]:
                            same = False
                            break
                    if not same:
                        break
            if not same:
                if dif_n >= dif_cell.shape[0]:
                    dif_cell = _grown_vector(dif_cell, dif_n + 1, 0)
                    dif_f1 = _grown_vector(dif_f1, dif_n + 1, 0)
                    dif_start = _grown_vector(dif_start, dif_n + 1, 0)
                    dif_len = _grown_vector(dif_len, dif_n + 1, 0)
                    dif_oldn = _grown_vector(dif_oldn, dif_n + 1, 0)
                    dif_prev = _grown_vector(dif_prev, dif_n + 1, 0)
                if st[NDVEC] + nk > dvec.shape[0]:
                    dvec = _grown_rows(dvec, st[NDVEC] + nk)
                dif_cell[dif_n] = n
                dif_f1[dif_n] = f1
                dif_start[dif_n] = st[NDVEC]
                dif_len[dif_n] = nk
                dif_oldn[dif_n] = on
                for i in range(nk):
                    for c in range(ncost):
                        dvec[st[NDVEC] + i, c] = keep_rows[i, c]
                st[NDVEC] += nk
                dif_prev[dif_n] = mi[n, M_LAST]
                dif_n += 1
                mi[n, M_LAST] = dif_n
                st[ADDED] += nk
                st[REMOVED] += on
            if nk:
                if src_n - st[SRC_KEEP] + nk > src.shape[0]:
                    src = _grown_ring(src, st[SRC_KEEP], src_n, src_n - st[SRC_KEEP] + nk)
                rmask = src.shape[0] - 1
                for i in range(nk):
                    p = src_n & rmask
                    src[p, 0] = n
                    for c in range(ncost):
                        src[p, 1 + c] = keep_rows[i, c]
                        if keep_rows[i, c] > st[TOP]:
                            st[TOP] = keep_rows[i, c]
                    src_n += 1
                if pack:
                    if merged.shape[0] < fsize + nk:
                        merged = _grown_rows(merged, fsize + nk)
                    k = _merge_front2(pool, fs, fsize, keep_rows, nk, merged)
                    pool = _store_front(mi, n, M_FNS, pool, merged, k, st)
                else:
                    for i in range(nk):
                        for c in range(ncost):
                            vec[c] = keep_rows[i, c]
                        pool = _front_insert(mi, n, M_FNS, pool, vec, st)
            if fl & F_CHG:
                continue
            # Leave when the new front is the old one again.
            fsz = mi[n, M_FNN]
            if fsz == mi[n, M_FON]:
                fs, os_ = mi[n, M_FNS], mi[n, M_FOS]
                equal = True
                for i in range(fsz):
                    for c in range(ncost):
                        if pool[fs + i, c] != pool[os_ + i, c]:
                            equal = False
                            break
                    if not equal:
                        break
                if equal:
                    mi[n, M_FLAGS] &= ~F_ACT
                    st[NACT] -= 1
        st[NCAND] = 0
        for a in range(na):
            n = alist[a]
            fl = mi[n, M_FLAGS]
            if (fl >> TST_SHIFT) != lid and (fl & (F_ACT | F_CHG)) == F_ACT:
                mi[n, M_FLAGS] = fl & ~F_ACT
                st[NACT] -= 1
        st[SETTLED] += nt
        work += nt
        close_layer(st, idx, f1, src_n, dif_n, lay_of, lay_f1, lay_src, lay_dif, smax)
        st[WORK] += work
        if st[WORK] >= stop:
            code = PAUSE
            break
    return (code, lay_of, lay_f1, lay_src, lay_dif, src, dif_cell, dif_f1, dif_start, dif_len,
            dif_oldn, dif_prev, dvec, ev, dhead, dn, cand, pool, alist, touched)


@numba.njit(cache=True, nogil=True)
def _front_insert(mi, n, col, pool, vec, st):
    """
    Insert ``vec`` (weakly dominated by none) into a front of ``n``; return the pool.

    ``col`` is M_FNS or M_FOS (start; size and capacity follow).  The
    vectors it weakly dominates go; the front stays sorted (lexicographic).
    A full block moves to the end of the pool at twice its size.
    """
    ncost = vec.shape[0]
    s, size, cap = mi[n, col], mi[n, col + 1], mi[n, col + 2]
    w = s
    pos = -1
    for i in range(s, s + size):
        gone = True
        for c in range(ncost):
            if vec[c] > pool[i, c]:
                gone = False
                break
        if gone:
            continue
        if pos < 0:
            later = False
            for c in range(ncost):
                if vec[c] != pool[i, c]:
                    later = vec[c] < pool[i, c]
                    break
            if later:
                pos = w
        if w != i:
            for c in range(ncost):
                pool[w, c] = pool[i, c]
        w += 1
    size = w - s
    if pos < 0:
        pos = s + size
    if size + 1 > cap:
        new_cap = max(4, 2 * cap)
        while new_cap < size + 1:
            new_cap *= 2
        if st[POOL_USED] + new_cap > pool.shape[0]:
            pool = _grown_rows(pool, st[POOL_USED] + new_cap)
        ns = st[POOL_USED]
        st[POOL_USED] = ns + new_cap
        for i in range(size):
            for c in range(ncost):
                pool[ns + i, c] = pool[s + i, c]
        pos = ns + (pos - s)
        s = ns
        mi[n, col] = ns
        mi[n, col + 2] = new_cap
    for i in range(s + size, pos, -1):
        for c in range(ncost):
            pool[i, c] = pool[i - 1, c]
    for c in range(ncost):
        pool[pos, c] = vec[c]
    mi[n, col + 1] = size + 1
    return pool


@numba.njit(cache=True, nogil=True)
def fill_runs(oo, oc, no, nc, cells, start, dif_f1, rstart, rlen, dvec, runs):
    """
    Write the new CSR: old labels, the runs of the diffs in place of the old runs.

    As :func:`._numba_repair.fill`, with a diff replacing every old label of
    its f1 by its run (``dvec[rstart : rstart + rlen]``, cost vectors).
    """
    nrow = oc.shape[0]
    cur = 0
    for a in range(cells.shape[0]):
        c = cells[a]
        copy_cells(oo, oc, no, nc, cur, c, runs)
        i, hi = oo[c], oo[c + 1]
        k, k_end = start[a], start[a + 1]
        o = no[c]
        while i < hi or k < k_end:
            if k == k_end or (i < hi and oc[0, i] < dif_f1[k]):
                for r in range(nrow):
                    nc[r, o] = oc[r, i]
                o += 1
                i += 1
                continue
            while i < hi and oc[0, i] == dif_f1[k]:
                i += 1
            for j in range(rlen[k]):
                nc[0, o] = dif_f1[k]
                for r in range(1, nrow):
                    nc[r, o] = dvec[rstart[k] + j, r - 1]
                o += 1
            k += 1
        cur = c + 1
    copy_cells(oo, oc, no, nc, cur, oo.shape[0] - 1, runs)


@numba.njit(cache=True, nogil=True)
def _merge_front2(pool, s, size, rows, nr, out):
    """
    Write to ``out`` the least vectors of a staircase front and a staircase run; return how many.

    Both sorted (c1 up, c2 down); a vector stays when its c2 is below every
    earlier one's (weak dominance in two components).
    """
    i, j, k = s, 0, 0
    best = INF
    end = s + size
    while i < end or j < nr:
        if j >= nr or (i < end and (pool[i, 0] < rows[j, 0]
                                    or (pool[i, 0] == rows[j, 0] and pool[i, 1] <= rows[j, 1]))):
            x0, x1 = pool[i, 0], pool[i, 1]
            i += 1
        else:
            x0, x1 = rows[j, 0], rows[j, 1]
            j += 1
        if x1 < best:
            out[k, 0] = x0
            out[k, 1] = x1
            k += 1
            best = x1
    return k


@numba.njit(cache=True, nogil=True)
def _store_front(mi, n, col, pool, rows, k, st):
    """Make ``rows[:k]`` the front of ``n`` at ``col`` (M_FNS or M_FOS); return the pool."""
    if k > mi[n, col + 2]:
        cap = max(4, 2 * mi[n, col + 2])
        while cap < k:
            cap *= 2
        if st[POOL_USED] + cap > pool.shape[0]:
            pool = _grown_rows(pool, st[POOL_USED] + cap)
        mi[n, col] = st[POOL_USED]
        mi[n, col + 2] = cap
        st[POOL_USED] += cap
    s = mi[n, col]
    for i in range(k):
        for c in range(pool.shape[1]):
            pool[s + i, c] = rows[i, c]
    mi[n, col + 1] = k
    return pool
