"""
Compiled (numba) kernels of the incremental repair (:mod:`.repair`: the method, its proof).

Imported only when numba imports, as :mod:`._numba_kernels`.  The repair
walks the f1 values a database can hold (multiples of ``g``, the gcd of the
step lengths) in increasing order; at each value it settles the labels of
the *active* cells only, the cells whose labels may differ from the
previous database's there.  Everything else is read from the previous
database, which is never written.

Each padded cell has one row of ``ci`` (eight int64, one cache line, zero
until the repair reaches the cell, so that untouched parts of the map cost
no memory): its state while active (``X_G2``: the smallest cost component
of its new labels so far), its cursor into the previous database while
watched (``X_OCUR`` up to ``X_OHI``, the old state ``X_OSTATE`` of the old
labels passed, the f1 the watch started at ``X_WSINCE``), its latest
difference (``X_LAST``, a diff id + 1), its old label at the layer being
settled (``X_OLDV``) and its flags and layer
stamp (``X_FLAGS``).  A cell is *watched* while it or a neighbour is
active (it stops at its next cursor step once neither is): a watched
cell's cursor passes its old labels layer by layer, as checks when it is
active, as sources for its active neighbours when it is not.

Kernels return to the driver every ``pause`` units of work and before a
layer whose buffers might be too small (``GROW``: the ``st[NEED_*]`` slots
say how large each must be); nothing of that layer is done then.
"""

import numba
import numpy as np

from ._numba_kernels import first_at

# Return codes.
DONE, GROW, PAUSE = 0, 1, 3
# Slots of the state vector: the f1 index of the next layer (f1 = index * g), layers
# recorded, sources and diffs recorded, the layer stamp, active cells, the first source
# still needed, the event and deferred pools (high water, free-list head, free count),
# work done, labels added and removed, the largest value settled, the sizes a GROW asks
# for, labels settled, the last layer recorded, the seeds; then counters of what the
# repair did (activations, cursor steps, deferred candidates, windows handed over).
(IDX, NL, NSRC, NDIF, LID, NACT, SRC_KEEP, EV_USED, EV_FREE, EV_NFREE, DN_USED, DN_FREE,
 DN_NFREE, WORK, ADDED, REMOVED, TOP, NEED_SRC, NEED_DIF, NEED_EV, NEED_DN, NEED_TOUCH,
 NEED_LAYERS, NEED_ACT, SETTLED, LAST_IDX, NSEED, N_ACT, N_STEP, N_DEFER,
 N_WINDOW) = range(31)
# (The multi-objective kernel, :mod:`._numba_repair_multi`, uses the slots after these.)
STATE_SLOTS = 36
# Columns of a cell's row (see the module docstring).
X_G2, X_OCUR, X_OHI, X_OSTATE, X_WSINCE, X_LAST, X_OLDV, X_FLAGS = range(8)
# Flags: active, inputs changed (never leaves), watched, lowered in this layer, on the
# layer's activation list, may receive labels; the layer stamp above them.
F_ACT, F_CHG, F_WATCH, F_LOW, F_LISTED, F_REC = 1, 2, 4, 8, 16, 32
TST_SHIFT = 16
LOW_BITS = (1 << TST_SHIFT) - 1
# Columns of an event (a cursor step) and of a deferred candidate.
E_NEXT, E_CELL, E_SINCE = range(3)
D_NEXT, D_CELL, D_VAL = range(3)
# No label: the value of an absent label; INF: the state of a cell with no label yet.
NONE = -1
INF = np.int64(1) << np.int64(62)


@numba.njit(inline='always', nogil=True)
def pool_take(st, pool, used, head, nfree):
    """
    Return a row of ``pool`` (events or deferred candidates) to fill: a freed one, else a new one.

    Freed rows form a list through their column 0 (``E_NEXT``, ``D_NEXT``),
    its head at ``st[head]`` and its length at ``st[nfree]``; ``st[used]``
    is the high water (the driver grows the pool before a layer).
    """
    e = st[head]
    if e >= 0:
        st[head] = pool[e, 0]
        st[nfree] -= 1
    else:
        e = st[used]
        st[used] = e + 1
    return e


@numba.njit(inline='always', nogil=True)
def pool_give(st, pool, e, head, nfree):
    """Put row ``e`` of ``pool`` back on its free list (:func:`pool_take`)."""
    pool[e, 0] = st[head]
    st[head] = e
    st[nfree] += 1


@numba.njit(cache=True, nogil=True)
def layer_demand(st, idx, g, qstep, moves_of, lay_of, lay_dif, ehead, dhead):
    """
    Return ``(busy, acts)`` of the layer at f1 index ``idx`` (either kernel).

    ``busy``: seeds, source layers one step before, cursor steps or deferred
    candidates there; ``acts``: at most that many cells are activated there.
    """
    busy = idx == 0 and st[NSEED] > 0
    acts = st[NSEED] if idx == 0 else 0
    for q in range(qstep.shape[0]):
        j = idx - qstep[q] // g
        if j >= 0 and j < lay_of.shape[0] and lay_of[j] >= 0:
            busy = True
            li = lay_of[j]
            acts += moves_of[q] * (lay_dif[li] - (lay_dif[li - 1] if li > 0 else 0))
    if idx < ehead.shape[0] and ehead[idx] >= 0:
        busy = True
    if idx < dhead.shape[0] and dhead[idx] >= 0:
        busy = True
    return busy, acts


@numba.njit(cache=True, nogil=True)
def walk_over(st, idx, wmax):
    """
    Return True when the walk ends at a layer with nothing to do (either kernel).

    No difference can reach a cell any more (none within one longest step)
    and no active cell has anything left to receive.
    """
    return idx > st[LAST_IDX] + wmax and st[DN_USED] == st[DN_NFREE] and (
        st[NACT] == 0 or st[EV_USED] == st[EV_NFREE])


@numba.njit(cache=True, nogil=True)
def activation_list(st, idx, g, qstep, qof, off, rec, lay_of, lay_dif, dif_cell, rows, col,
                    seeds, alist):
    """
    Fill ``alist`` with the cells to activate at f1 index ``idx``; return how many.

    The seeds at f1 = 0, then every receiving cell next to a cell whose label
    (run) differs at f1 - step, through a move of that step, unless active or
    listed already (``rows[:, col]``: the flags of either kernel).
    """
    na = 0
    if idx == 0:
        for k in range(st[NSEED]):
            alist[na] = seeds[k]
            na += 1
    for q in range(qstep.shape[0]):
        j = idx - qstep[q] // g
        if j < 0 or j >= lay_of.shape[0] or lay_of[j] < 0:
            continue
        li = lay_of[j]
        for k in range(lay_dif[li - 1] if li > 0 else 0, lay_dif[li]):
            m = dif_cell[k]
            for d in range(8):
                if qof[d] != q:
                    continue
                n = m + off[d]
                if rec[n] and (rows[n, col] & (F_ACT | F_LISTED)) == 0:
                    rows[n, col] |= F_LISTED
                    alist[na] = n
                    na += 1
    return na


@numba.njit(cache=True, nogil=True)
def close_layer(st, idx, f1, src_n, dif_n, lay_of, lay_f1, lay_src, lay_dif, smax):
    """
    Record the layer just settled (when it holds sources or diffs) and move on (either kernel).

    The ring keeps the sources of the layers less than one longest step ago.
    """
    nl = st[NL]
    if src_n > st[NSRC] or dif_n > st[NDIF]:
        lay_of[idx] = nl
        lay_f1[nl] = f1
        lay_src[nl] = src_n
        lay_dif[nl] = dif_n
        st[NL] = nl + 1
        st[LAST_IDX] = idx
        if f1 > st[TOP]:
            st[TOP] = f1
    st[NSRC], st[NDIF] = src_n, dif_n
    for li in range(st[NL] - 1, -1, -1):
        if lay_f1[li] + smax <= f1:
            st[SRC_KEEP] = max(st[SRC_KEEP], lay_src[li])
            break
    st[IDX] = idx + 1


@numba.njit(cache=True, nogil=True)
def bi_repair(st, g, qstep, qof, off, step, cost, rec, flat, oo, oc, ci, seeds, seed_g2,
              lay_of, lay_f1, lay_src, lay_dif, src, dif_cell, dif_f1, dif_new, dif_oldp,
              dif_prev, ehead, ecnt, ev, dhead, dn, alist, touched, pause):
    """
    Repair a two-objective database layer by layer until done, paused or out of room.

    ``cost``, ``rec`` (may receive a label) and ``flat`` (padded -> flat
    index) describe the new inputs; ``oo``, ``oc`` are the previous
    database's CSR (read only).  ``seeds`` are the cells whose inputs
    changed, activated at f1 = 0 with the state ``seed_g2`` (INF, or a goal's
    new cost: a goal settles its one label at f1 = 0).  Layer ``nl`` of the
    new values at f1 ``lay_f1[nl]`` (``lay_of[f1 // g]``) holds the sources
    ``lay_src[nl - 1]:lay_src[nl]`` (rows ``(cell, f2)`` of the ring
    ``src``, absolute positions) and the diffs ``lay_dif[nl - 1]:lay_dif[nl]``
    (``dif_prev`` chains the diffs of a cell, ids + 1).  ``ehead`` /
    ``dhead`` are per f1 index the lists of cursor steps (rows of ``ev``)
    and of deferred candidates (rows of ``dn``).

    No helper is called in the loops (the code is written out instead): an
    array passed to a call costs atomic reference counting, inlined or not.
    """
    nq = qstep.shape[0]
    smax = qstep[nq - 1]
    wmax = smax // g
    rmask = src.shape[0] - 1
    stop = st[WORK] + pause
    moves_of = np.zeros(nq, dtype=np.int64)
    for d in range(8):
        moves_of[qof[d]] += 1
    while True:
        idx = st[IDX]
        f1 = idx * g
        nl = st[NL]
        busy, acts = layer_demand(st, idx, g, qstep, moves_of, lay_of, lay_dif, ehead, dhead)
        if not busy:
            if walk_over(st, idx, wmax):
                return DONE
            st[IDX] = idx + 1
            continue
        if acts > alist.shape[0]:
            st[NEED_ACT] = acts
            return GROW
        if idx + wmax + 2 > lay_of.shape[0] or nl + 2 > lay_f1.shape[0] \
                or idx + wmax + 2 > dhead.shape[0]:
            st[NEED_LAYERS] = max(idx + wmax + 2, nl + 2)
            return GROW
        # A. The cells to activate.
        na = activation_list(st, idx, g, qstep, qof, off, rec, lay_of, lay_dif, dif_cell, ci,
                             X_FLAGS, seeds, alist)
        # Room for the layer (nothing is done yet when a buffer must grow): a touched
        # cell is active, a cursor step settles one source, an activation starts nine
        # cursors and defers at most one label per f1 of the window from each neighbour.
        events = (ecnt[idx] if idx < ecnt.shape[0] else 0) + 9 * na
        touch_bound = st[NACT] + na
        short = False
        if touch_bound > touched.shape[0]:
            st[NEED_TOUCH] = touch_bound
            short = True
        if st[NSRC] - st[SRC_KEEP] + events + touch_bound > src.shape[0]:
            st[NEED_SRC] = st[NSRC] - st[SRC_KEEP] + events + touch_bound
            short = True
        if st[NDIF] + touch_bound > dif_cell.shape[0]:
            st[NEED_DIF] = st[NDIF] + touch_bound
            short = True
        if st[EV_USED] + 9 * na > ev.shape[0]:
            st[NEED_EV] = st[EV_USED] + 9 * na
            short = True
        if st[DN_USED] + 8 * wmax * na + na > dn.shape[0]:
            st[NEED_DN] = st[DN_USED] + 8 * wmax * na + na
            short = True
        if short:
            for a in range(na):
                ci[alist[a], X_FLAGS] &= ~F_LISTED
            return GROW
        lid = st[LID] + 1
        st[LID] = lid
        nt = 0
        work = 0
        src_n, dif_n = st[NSRC], st[NDIF]
        for a in range(na):
            n = alist[a]
            seeded = idx == 0 and a < st[NSEED]
            receives = rec[n] != 0
            ci[n, X_FLAGS] = (ci[n, X_FLAGS] & ~F_LISTED) | F_ACT | (F_CHG if seeded else 0) \
                | (F_REC if receives else 0)
            st[NACT] += 1
            st[N_ACT] += 1
            work += 1
            # The cell itself (d = 8: its cursor checks its old labels from here on), then
            # its neighbours if it receives: watched, they feed it their labels of
            # [f1 - s, f1) that no layer holds as sources (deferred to f1 or later).
            for dd in range(9):
                d = 8 - dd
                if d == 8:
                    m, s = n, 0
                elif not receives or (seeded and seed_g2[a] != INF):
                    break
                else:
                    m, s = n - off[d], step[d]
                if (ci[m, X_FLAGS] & F_WATCH) == 0:
                    # Start watching m: its cursor at its first old label at f1 or after.
                    ci[m, X_FLAGS] |= F_WATCH
                    ci[m, X_WSINCE] = f1
                    ml = flat[m]
                    lo, hi = (oo[ml], oo[ml + 1]) if ml >= 0 else (0, 0)
                    b_lo = first_at(oc, lo, hi, f1)
                    ci[m, X_OCUR] = b_lo
                    ci[m, X_OHI] = hi
                    ci[m, X_OSTATE] = oc[1, b_lo - 1] if b_lo > lo else INF
                    if b_lo < hi:
                        e = pool_take(st, ev, EV_USED, EV_FREE, EV_NFREE)
                        b = oc[0, b_lo] // g
                        ev[e, E_CELL] = m
                        ev[e, E_SINCE] = f1
                        ev[e, E_NEXT] = ehead[b]
                        ehead[b] = e
                        ecnt[b] += 1
                if d == 8:
                    # Its state below f1 is the old one (its labels below f1 are old ones);
                    # a goal whose cost changed gets its one label, at f1 = 0.
                    if seeded:
                        ci[n, X_G2] = INF
                        if seed_g2[a] != INF:
                            e = pool_take(st, dn, DN_USED, DN_FREE, DN_NFREE)
                            dn[e, D_CELL] = n
                            dn[e, D_VAL] = seed_g2[a]
                            dn[e, D_NEXT] = dhead[0]
                            dhead[0] = e
                    else:
                        ci[n, X_G2] = ci[n, X_OSTATE]
                    continue
                if ci[m, X_WSINCE] <= f1 - s:
                    continue
                ml = flat[m]
                if ml < 0:
                    continue
                st[N_WINDOW] += 1
                # The new labels of m in the window: its old ones there, as its diffs
                # replace them (phase 0), then the diffs that add a label at an f1 where it
                # had none (phase 1).
                mlo, mhi = oo[ml], oo[ml + 1]
                j = first_at(oc, mlo, mhi, f1 - s)
                k2 = ci[m, X_LAST] - 1
                phase = 0
                while True:
                    if phase == 0:
                        if j < mhi and oc[0, j] < f1:
                            t = oc[0, j]
                            v = oc[1, j]
                            j += 1
                            k = ci[m, X_LAST] - 1
                            while k >= 0 and dif_f1[k] > t:
                                k = dif_prev[k] - 1
                            if k >= 0 and dif_f1[k] == t:
                                v = dif_new[k]
                        else:
                            phase = 1
                            continue
                    elif k2 >= 0 and dif_f1[k2] >= f1 - s:
                        t = dif_f1[k2]
                        v = NONE if dif_oldp[k2] else dif_new[k2]
                        k2 = dif_prev[k2] - 1
                    else:
                        break
                    if v == NONE:
                        continue
                    st[N_DEFER] += 1
                    e = pool_take(st, dn, DN_USED, DN_FREE, DN_NFREE)
                    b = (t + s) // g
                    dn[e, D_CELL] = n
                    dn[e, D_VAL] = v + cost[n]
                    dn[e, D_NEXT] = dhead[b]
                    dhead[b] = e
        # B. The cursor steps at f1: checks of active cells, sources of the others; a
        #    cell with no active neighbour left stops being watched here.
        if idx < ehead.shape[0]:
            e = ehead[idx]
            ehead[idx] = -1
            ecnt[idx] = 0
            while e >= 0:
                nxt_e = ev[e, E_NEXT]
                m = ev[e, E_CELL]
                fl = ci[m, X_FLAGS]
                keep = ev[e, E_SINCE] == ci[m, X_WSINCE] and (fl & F_WATCH) != 0
                if keep and (fl & F_ACT) == 0:
                    keep = False
                    for d in range(8):
                        if ci[m + off[d], X_FLAGS] & F_ACT:
                            keep = True
                            break
                    if not keep:
                        ci[m, X_FLAGS] = fl & ~F_WATCH
                if keep:
                    work += 1
                    st[N_STEP] += 1
                    i = ci[m, X_OCUR]
                    v = oc[1, i]
                    if fl & F_ACT:
                        if (fl >> TST_SHIFT) != lid:
                            ci[m, X_FLAGS] = (fl & LOW_BITS & ~F_LOW) | (lid << TST_SHIFT)
                            touched[nt] = m
                            nt += 1
                        ci[m, X_OLDV] = v
                    else:
                        p = src_n & rmask
                        src[p, 0] = m
                        src[p, 1] = v
                        src_n += 1
                    ci[m, X_OCUR] = i + 1
                    ci[m, X_OSTATE] = v
                    keep = i + 1 < ci[m, X_OHI]
                    if keep:
                        b = oc[0, i + 1] // g
                        ev[e, E_NEXT] = ehead[b]
                        ehead[b] = e
                        ecnt[b] += 1
                if not keep:
                    pool_give(st, ev, e, EV_FREE, EV_NFREE)
                e = nxt_e
        # C. Candidates: the sources of the layers one step before, moved into the active
        #    cells next to them, then the deferred ones.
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
            while k < k_end or e >= 0:
                if k < k_end:
                    p = k & rmask
                    m = src[p, 0]
                    v = src[p, 1]
                    k += 1
                    moves = 8
                else:
                    nxt_e = dn[e, D_NEXT]
                    m = dn[e, D_CELL]
                    v = dn[e, D_VAL]
                    pool_give(st, dn, e, DN_FREE, DN_NFREE)
                    e = nxt_e
                    moves = 1
                for d in range(moves):
                    if moves == 8:
                        if qof[d] != q:
                            continue
                        n = m + off[d]
                        if (ci[n, X_FLAGS] & (F_ACT | F_REC)) != F_ACT | F_REC:
                            continue
                        nv = v + cost[n]
                    else:
                        n = m
                        if (ci[n, X_FLAGS] & F_ACT) == 0:
                            continue
                        nv = v
                    if nv < ci[n, X_G2]:
                        ci[n, X_G2] = nv
                        fl = ci[n, X_FLAGS]
                        if (fl >> TST_SHIFT) != lid:
                            fl = (fl & LOW_BITS) | (lid << TST_SHIFT)
                            ci[n, X_OLDV] = NONE
                            touched[nt] = n
                            nt += 1
                        ci[n, X_FLAGS] = fl | F_LOW
        # D. Settle the touched cells: their labels become sources, their differences
        #    diffs, and a cell whose state is the old one again leaves.
        for a in range(nt):
            n = touched[a]
            fl = ci[n, X_FLAGS]
            new = ci[n, X_G2] if fl & F_LOW else NONE
            old = ci[n, X_OLDV]
            if new != NONE:
                p = src_n & rmask
                src[p, 0] = n
                src[p, 1] = new
                src_n += 1
                if new > st[TOP]:
                    st[TOP] = new
            if new != old:
                dif_cell[dif_n] = n
                dif_f1[dif_n] = f1
                dif_new[dif_n] = new
                dif_oldp[dif_n] = old != NONE
                dif_prev[dif_n] = ci[n, X_LAST]
                dif_n += 1
                ci[n, X_LAST] = dif_n
                if new != NONE:
                    st[ADDED] += 1
                if old != NONE:
                    st[REMOVED] += 1
            if (fl & F_CHG) == 0 and ci[n, X_G2] == ci[n, X_OSTATE]:
                ci[n, X_FLAGS] = fl & ~F_ACT
                st[NACT] -= 1
        # An activated cell that nothing reached here kept the old state: it leaves too.
        for a in range(na):
            n = alist[a]
            fl = ci[n, X_FLAGS]
            if (fl >> TST_SHIFT) != lid and (fl & (F_ACT | F_CHG)) == F_ACT:
                ci[n, X_FLAGS] = fl & ~F_ACT
                st[NACT] -= 1
        st[SETTLED] += nt
        work += nt
        close_layer(st, idx, f1, src_n, dif_n, lay_of, lay_f1, lay_src, lay_dif, smax)
        st[WORK] += work
        if st[WORK] >= stop:
            return PAUSE


@numba.njit(cache=True, nogil=True)
def top_f1(oo, oc):
    """Return the largest path length of a CSR database (its cells' last labels)."""
    top = 0
    for c in range(oo.shape[0] - 1):
        if oo[c + 1] > oo[c] and oc[0, oo[c + 1] - 1] > top:
            top = oc[0, oo[c + 1] - 1]
    return top


@numba.njit(cache=True, nogil=True)
def group_by_cell(dif_flat, ndif, pos):
    """
    Return ``(cells, start, slot)``: the diffs grouped by flat cell (either kernel).

    ``cells`` are the cells with diffs (sorted), the diffs of ``cells[a]``
    take the places ``start[a]:start[a + 1]`` and diff ``k`` the place
    ``slot[k]`` (a counting sort: the diffs come in f1 order and keep it
    within a cell).  ``pos`` is a zeroed int64 array over the flat cells
    (only the pages of cells with diffs are touched).
    """
    ncell = 0
    for k in range(ndif):
        c = dif_flat[k]
        if pos[c] == 0:
            ncell += 1
        pos[c] += 1
    cells = np.empty(ncell, dtype=np.int64)
    a = 0
    for k in range(ndif):
        c = dif_flat[k]
        if pos[c] > 0:
            cells[a] = c
            a += 1
            pos[c] = -pos[c]
    cells.sort()
    start = np.empty(ncell + 1, dtype=np.int64)
    start[0] = 0
    for a in range(ncell):
        c = cells[a]
        start[a + 1] = start[a] - pos[c]
        pos[c] = start[a]
    slot = np.empty(ndif, dtype=np.int64)
    for k in range(ndif):
        c = dif_flat[k]
        slot[k] = pos[c]
        pos[c] += 1
    return cells, start, slot


@numba.njit(cache=True, nogil=True)
def shifted_offsets(oo, cells, start, gain):
    """Return the new CSR index: the old one shifted by each cell's labels gained (grouped)."""
    ncells = oo.shape[0] - 1
    offsets = np.empty(ncells + 1, dtype=np.int64)
    offsets[0] = 0
    a = 0
    shift = 0
    for c in range(ncells):
        if a < cells.shape[0] and cells[a] == c:
            for k in range(start[a], start[a + 1]):
                shift += gain[k]
            a += 1
        offsets[c + 1] = oo[c + 1] + shift
    return offsets


@numba.njit(cache=True, nogil=True)
def copy_cells(oo, oc, no, nc, c0, c1, runs):
    """
    Copy the labels of flat cells ``c0:c1`` (none of them changed) to their new places.

    A block of at least ``runs[0, 1]`` labels is only recorded (``runs[0, 0]``
    counts them, row ``1 + k`` is ``(old start, new start, length)``): the
    driver copies those with numpy (a memcpy; numba's slice copies of bytes
    run at a third of its speed).
    """
    s_old, e_old, s_new = oo[c0], oo[c1], no[c0]
    if e_old - s_old >= runs[0, 1]:
        k = runs[0, 0] + 1
        runs[k, 0], runs[k, 1], runs[k, 2] = s_old, s_new, e_old - s_old
        runs[0, 0] = k
        return
    for r in range(oc.shape[0]):
        nc[r, s_new:s_new + e_old - s_old] = oc[r, s_old:e_old]


@numba.njit(cache=True, nogil=True)
def carry_hints(oo, old, no, new, cells, runs):
    """Copy the hints ``old`` (1, n) of the cells not in ``cells`` (sorted) to ``new`` (1, n')."""
    cur = 0
    for a in range(cells.shape[0]):
        copy_cells(oo, old, no, new, cur, cells[a], runs)
        cur = cells[a] + 1
    copy_cells(oo, old, no, new, cur, oo.shape[0] - 1, runs)


@numba.njit(cache=True, nogil=True)
def fill(oo, oc, no, nc, cells, start, dif_f1, dif_new, runs):
    """
    Write the new CSR: old labels, and the diffs (grouped: :func:`group_by_cell`).

    A cell without diffs keeps its old labels (copied in blocks of cells), a
    cell with diffs merges its old labels with them: a diff replaces the old
    label of its f1 or adds one (``dif_new``; NONE: the label goes).
    """
    cur = 0
    for a in range(cells.shape[0]):
        c = cells[a]
        copy_cells(oo, oc, no, nc, cur, c, runs)
        i, hi = oo[c], oo[c + 1]
        k, k_end = start[a], start[a + 1]
        o = no[c]
        while i < hi or k < k_end:
            if k == k_end or (i < hi and oc[0, i] < dif_f1[k]):
                nc[0, o] = oc[0, i]
                nc[1, o] = oc[1, i]
                o += 1
                i += 1
                continue
            if i < hi and oc[0, i] == dif_f1[k]:
                i += 1
            if dif_new[k] != NONE:
                nc[0, o] = dif_f1[k]
                nc[1, o] = dif_new[k]
                o += 1
            k += 1
        cur = c + 1
    copy_cells(oo, oc, no, nc, cur, oo.shape[0] - 1, runs)
