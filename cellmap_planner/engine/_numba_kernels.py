"""
Compiled (numba) kernels of the build and of the queries.

Imported only when numba imports; :mod:`cellmap_planner.engine.compiled`
says so, and the package uses the numpy engine otherwise.  The kernels
compute exactly what the numpy ones do (the tests require identical
databases); they only replace numpy batches by loops.

The builds pull a layer's candidates from the layers one step length
before it (the two-objective build on one or more threads: see
:func:`bi_layers`).  The query walk queues them instead: candidates wait
in one FIFO queue per distinct step length (two: straight and diagonal):
a label of path length f1 pushes its moves with f1 - step,
and layers are taken in decreasing f1, so
every queue stays sorted by f1 and the next layer is at the heads.  Memory
follows the pending candidates only, whatever the step lengths, and empty
f1 values are never visited.  All the pushes of one layer into one queue
share their f1: a queue keeps *runs* ``(f1, end)``, one per pushing layer,
rather than an f1 per entry.  Queues and runs are circular buffers whose
capacity is a power of two: entry ``i`` of queue ``q`` is at
``[q, i & (cap - 1)]``.

Kernels run in slices: a kernel returns to Python when a buffer must grow
(before touching the layer that needs it), and a build every ``pause``
labels, so that the driver can poll the cancel callback, report progress
and enforce ``max_labels``.  Kernels never reallocate, and helpers called
in inner loops are inlined: arrays passed to calls or rebound in loops cost
atomic reference counting, which dominated the queries.
"""

import sys

import numba
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
import numpy as np

# Return codes of the resumable kernels.
DONE, GROW_RING, GROW_OUT, PAUSE, GROW_POOL = 0, 1, 2, 3, 4
# Slots of the state vector of a build: labels, layers, stamp, and the size a GROW_*
# return asks for (queue capacity, labels of a layer, pool rows).
LABELS, LAYERS, STAMP, NEED = range(4)


@numba.njit(cache=True, nogil=True, inline='always')
def _next_layer(run_f1, run_end, r_head, r_tail, q_head, q_end, rising):
    """
    Return the f1 of the next layer (-1 when every queue is empty) and its size.

    ``q_end[q]`` is set past the entries of queue ``q`` in that layer (its
    head run when the run has that f1, else the head itself).
    """
    nq, rcap = run_f1.shape
    rmask = rcap - 1
    nxt = -1
    for q in range(nq):
        if r_head[q] < r_tail[q]:
            v = run_f1[q, r_head[q] & rmask]
            if nxt < 0 or (v < nxt if rising else v > nxt):
                nxt = v
    m = 0
    for q in range(nq):
        q_end[q] = q_head[q]
        if r_head[q] < r_tail[q] and run_f1[q, r_head[q] & rmask] == nxt:
            q_end[q] = run_end[q, r_head[q] & rmask]
            m += q_end[q] - q_head[q]
    return nxt, m


@numba.njit(cache=True, nogil=True, inline='always')
def _take_layer(r_head, q_head, q_end):
    """Drop the layer found by _next_layer from the heads (runs are never empty)."""
    for q in range(q_head.shape[0]):
        if q_end[q] > q_head[q]:
            r_head[q] += 1
            q_head[q] = q_end[q]


@numba.njit(cache=True, nogil=True, inline='always')
def _close_runs(run_f1, run_end, r_tail, q_tail, tail0, f1):
    """Record as runs the entries a layer pushed: queue ``q`` got f1 ``f1[q]``."""
    rmask = run_f1.shape[1] - 1
    for q in range(q_tail.shape[0]):
        if q_tail[q] > tail0[q]:
            k = r_tail[q] & rmask
            run_f1[q, k] = f1[q]
            run_end[q, k] = q_tail[q]
            r_tail[q] += 1


# Slot of a multi-objective build's state vector after NEED: the number of the first label
# held by its working store.
WBASE = 4
# Above every cost value: the running minimum of an empty staircase.
_ABOVE = np.iinfo(np.int64).max


@numba.njit(cache=True, nogil=True)
def multi_run(st, cost, offset, qof, qstep, receives, src_head, w_cell, w_vec, slot, f_start,
              f_size, f_cap, pool, pool_used, out_cell, out_vec, base, layer_f1, layer_end,
              pause):
    """
    Settle layers of three or more objectives (see :func:`bi_layers`).

    Candidates are not queued: the layer of path length ``f1`` takes, for
    every step length ``qstep[q]``, the labels settled in the layer of path
    length ``f1 - qstep[q]`` (layer ``src_head[q]``: the first layer that
    step ``q`` has not moved yet) and moves them to their neighbours by the
    moves ``d`` of that step (``qof[d] == q``).  The labels one cell settles
    in one layer are a *run*, in lexicographic order; a cell receives at
    most one run per move, so its candidates of a layer are the merge of at
    most 8 runs, shifted by its cost, and are never sorted, queued or
    checked twice.

    The recent layers' labels are kept in a working store ``w_cell, w_vec``
    (label ``i`` at ``i - st[WBASE]``), which drops the layers every step
    has moved when it is full; GROW_RING asks the driver for a larger one.

    ``pool`` holds, per cell, its truncated front (the cost components of
    the settled labels minus those weakly dominated by a later one) in a
    block ``pool[f_start[c] : f_start[c] + f_cap[c]]`` of which ``f_size[c]``
    rows are used; a block that must grow moves to the end of the pool at
    twice the size (or more), and the driver grows the pool when a layer
    could pass its end.  With two cost components a front is a staircase,
    sorted, and a cell's layer is one linear merge of it with the union of
    the runs (:func:`_union_runs`, :func:`_merge_front`); with more, the
    runs are merged in lexicographic order and every candidate is checked
    against the front (in insertion order), as it stands after the earlier
    ones.  ``slot`` is -1 for every cell between layers.
    """
    nq = qstep.shape[0]
    ncost = cost.shape[0]
    n, nl, wbase = st[LABELS], st[LAYERS], st[WBASE]
    stop = n + pause
    wcap = w_cell.shape[0]
    # Scratch of one layer, grown (rarely) when a layer needs more: the runs (next run of
    # the same target, first and end label), the targets (cell, first run, candidates).
    runs = np.empty((3, 1024), dtype=np.int64)
    tgts = np.empty((3, 1024), dtype=np.int64)
    # Scratch of one cell: two buffers for the union of its runs, the merged front.
    rbuf = np.empty((2, 64, ncost), dtype=pool.dtype)
    fbuf = np.empty((64, ncost), dtype=pool.dtype)
    code = DONE
    while True:
        f1 = -1
        for q in range(nq):
            if src_head[q] < nl:
                v = layer_f1[src_head[q]] + qstep[q]
                if f1 < 0 or v < f1:
                    f1 = v
        if f1 < 0:
            break
        # An upper bound of the runs and candidates of the layer.
        bound = 0
        for q in range(nq):
            h = src_head[q]
            if h < nl and layer_f1[h] + qstep[q] == f1:
                moves = 0
                for d in range(8):
                    if qof[d] == q:
                        moves += 1
                bound += moves * (layer_end[h] - (layer_end[h - 1] if h > 0 else 0))
        if n - wbase + bound > wcap:
            # Drop the layers every step has moved.
            keep = n
            for q in range(nq):
                h = src_head[q]
                if h < nl:
                    keep = min(keep, layer_end[h - 1] if h > 0 else 0)
            for i in range(keep - wbase, n - wbase):
                w_cell[i - (keep - wbase)] = w_cell[i]
                for a in range(ncost):
                    w_vec[a, i - (keep - wbase)] = w_vec[a, i]
            wbase = keep
            if n - wbase + bound > wcap:
                st[NEED] = n - wbase + bound
                code = GROW_RING
                break
        if bound > runs.shape[1]:
            runs = np.empty((3, max(bound, 2 * runs.shape[1])), dtype=np.int64)
            tgts = np.empty((3, runs.shape[1]), dtype=np.int64)
        # The runs, linked per target cell.
        nr = 0
        nt = 0
        cands = 0
        for q in range(nq):
            h = src_head[q]
            if h >= nl or layer_f1[h] + qstep[q] != f1:
                continue
            i = (layer_end[h - 1] if h > 0 else 0) - wbase
            end = layer_end[h] - wbase
            while i < end:
                c = w_cell[i]
                j = i + 1
                while j < end and w_cell[j] == c:
                    j += 1
                for d in range(8):
                    if qof[d] != q:
                        continue
                    p = c + offset[d]
                    if not receives[p]:
                        continue
                    t = slot[p]
                    if t < 0:
                        t = nt
                        nt += 1
                        slot[p] = t
                        tgts[0, t] = p
                        tgts[1, t] = -1
                        tgts[2, t] = 0
                    runs[0, nr] = tgts[1, t]
                    runs[1, nr] = i
                    runs[2, nr] = j
                    tgts[1, t] = nr
                    tgts[2, t] += j - i
                    cands += j - i
                    nr += 1
                i = j
        # Pool rows the layer may take: a cell receiving k candidates doubles its block
        # until it could hold f_size + k vectors.
        need = pool_used[0]
        most = 0
        for t in range(nt):
            p, k = tgts[0, t], tgts[2, t]
            size_cap = f_cap[p]
            while f_size[p] + k > size_cap:
                size_cap = max(4, 2 * size_cap)
                need += size_cap
            most = max(most, f_size[p] + k)
        if n - base + cands > out_cell.shape[0] or nl >= layer_f1.shape[0]:
            st[NEED] = cands
            code = GROW_OUT
        elif need > pool.shape[0]:
            st[NEED] = need
            code = GROW_POOL
        if code != DONE:
            for t in range(nt):
                slot[tgts[0, t]] = -1
            break
        if most > fbuf.shape[0]:
            size = max(most, 2 * fbuf.shape[0])
            rbuf = np.empty((2, size, ncost), dtype=pool.dtype)
            fbuf = np.empty((size, ncost), dtype=pool.dtype)
        for q in range(nq):
            h = src_head[q]
            if h < nl and layer_f1[h] + qstep[q] == f1:
                src_head[q] = h + 1
        start_n = n
        for t in range(nt):
            p = tgts[0, t]
            slot[p] = -1
            if ncost == 2:
                side, m = _union_runs(w_vec, runs, tgts[1, t], cost[0, p], cost[1, p], rbuf)
                n = _merge_front(pool, f_start, f_size, f_cap, pool_used, p, rbuf, side, m, fbuf,
                                 out_cell, out_vec, n - base, w_cell, w_vec, n - wbase) + n
                continue
            side, m = _merge_runs(w_vec, runs, tgts[1, t], cost[:, p], rbuf)
            for i in range(m):
                vec = rbuf[side, i]
                if _dominated(pool, f_start[p], f_size[p], vec):
                    continue
                _insert(pool, f_start, f_size, f_cap, pool_used, p, vec)
                out_cell[n - base] = p
                w_cell[n - wbase] = p
                for a in range(ncost):
                    out_vec[a, n - base] = vec[a]
                    w_vec[a, n - wbase] = vec[a]
                n += 1
        if n == start_n:
            continue
        layer_f1[nl] = f1
        layer_end[nl] = n
        nl += 1
        if n >= stop:
            code = PAUSE
            break
    st[LABELS], st[LAYERS], st[WBASE] = n, nl, wbase
    return code


@numba.njit(cache=True, nogil=True, inline='always')
def _union_runs(w_vec, runs, r, c0, c1, rbuf):
    """
    Return ``(side, m)``: the union of a target's runs is in ``rbuf[side, :m]``.

    Runs of two cost components are staircases (component 0 rising,
    component 1 falling); their union, shifted by the target's cost
    ``(c0, c1)``, keeps in lexicographic order the vectors not weakly
    dominated by an earlier one: a running minimum of component 1.
    """
    side, m = 0, 0
    first = True
    while r >= 0:
        a, b = runs[1, r], runs[2, r]
        r = runs[0, r]
        if first:
            for j in range(a, b):
                rbuf[0, j - a, 0] = w_vec[0, j] + c0
                rbuf[0, j - a, 1] = w_vec[1, j] + c1
            m = b - a
            first = False
            continue
        src, dst = side, 1 - side
        i, j, o = 0, a, 0
        best = _ABOVE
        while i < m and j < b:
            x0, x1 = rbuf[src, i, 0], rbuf[src, i, 1]
            y0, y1 = w_vec[0, j] + c0, w_vec[1, j] + c1
            if x0 < y0 or (x0 == y0 and x1 <= y1):
                i += 1
            else:
                x0, x1 = y0, y1
                j += 1
            if x1 < best:
                rbuf[dst, o, 0] = x0
                rbuf[dst, o, 1] = x1
                o += 1
                best = x1
        # What remains of either is a staircase: past its first survivor all survive.
        while i < m and rbuf[src, i, 1] >= best:
            i += 1
        while i < m:
            rbuf[dst, o, 0] = rbuf[src, i, 0]
            rbuf[dst, o, 1] = rbuf[src, i, 1]
            o += 1
            i += 1
        while j < b and w_vec[1, j] + c1 >= best:
            j += 1
        while j < b:
            rbuf[dst, o, 0] = w_vec[0, j] + c0
            rbuf[dst, o, 1] = w_vec[1, j] + c1
            o += 1
            j += 1
        side, m = dst, o
    return side, m


@numba.njit(cache=True, nogil=True, inline='always')
def _merge_front(pool, f_start, f_size, f_cap, pool_used, p, rbuf, side, m, fbuf, out_cell,
                 out_vec, o, w_cell, w_vec, wo):
    """
    Merge the staircase ``rbuf[side, :m]`` of candidates into the front of cell ``p``.

    Front and candidates are merged in lexicographic order (a front vector
    before an equal candidate) keeping the vectors below the running
    minimum of component 1: a candidate that survives is settled (written
    at ``out_*[o]`` and ``w_*[wo]`` on), a front vector that does not is
    dropped.  The front before the first candidate is not touched, the
    merged part goes through ``fbuf``, and what follows only shifts.
    Return the number of labels settled.
    """
    s, size = f_start[p], f_size[p]
    end = s + size
    x0, x1 = rbuf[side, 0, 0], rbuf[side, 0, 1]
    lo, hi = s, end
    while lo < hi:
        mid = (lo + hi) >> 1
        if pool[mid, 0] < x0 or (pool[mid, 0] == x0 and pool[mid, 1] <= x1):
            lo = mid + 1
        else:
            hi = mid
    a = lo
    best = pool[a - 1, 1] if a > s else _ABOVE
    i, k, settled = a, 0, 0
    for e in range(m):
        x0, x1 = rbuf[side, e, 0], rbuf[side, e, 1]
        while i < end and (pool[i, 0] < x0 or (pool[i, 0] == x0 and pool[i, 1] <= x1)):
            if pool[i, 1] < best:
                fbuf[k, 0] = pool[i, 0]
                fbuf[k, 1] = pool[i, 1]
                k += 1
                best = pool[i, 1]
            i += 1
        if x1 < best:
            fbuf[k, 0] = x0
            fbuf[k, 1] = x1
            k += 1
            best = x1
            out_cell[o + settled] = p
            out_vec[0, o + settled] = x0
            out_vec[1, o + settled] = x1
            w_cell[wo + settled] = p
            w_vec[0, wo + settled] = x0
            w_vec[1, wo + settled] = x1
            settled += 1
    while i < end and pool[i, 1] >= best:
        i += 1
    # The front becomes pool[s:a], fbuf[:k], pool[i:end].
    tail = end - i
    new_size = (a - s) + k + tail
    if new_size > f_cap[p]:
        new_cap = f_cap[p]
        while new_cap < new_size:
            new_cap = max(4, 2 * new_cap)
        ns = pool_used[0]
        pool_used[0] = ns + new_cap
        for j in range(a - s):
            pool[ns + j, 0] = pool[s + j, 0]
            pool[ns + j, 1] = pool[s + j, 1]
        for j in range(tail):
            pool[ns + a - s + k + j, 0] = pool[i + j, 0]
            pool[ns + a - s + k + j, 1] = pool[i + j, 1]
        a = ns + a - s
        f_start[p] = ns
        f_cap[p] = new_cap
    elif a + k > i:
        for j in range(tail - 1, -1, -1):
            pool[a + k + j, 0] = pool[i + j, 0]
            pool[a + k + j, 1] = pool[i + j, 1]
    elif a + k < i:
        for j in range(tail):
            pool[a + k + j, 0] = pool[i + j, 0]
            pool[a + k + j, 1] = pool[i + j, 1]
    for j in range(k):
        pool[a + j, 0] = fbuf[j, 0]
        pool[a + j, 1] = fbuf[j, 1]
    f_size[p] = new_size
    return settled


@numba.njit(cache=True, nogil=True, inline='always')
def _merge_runs(w_vec, runs, r, shift, rbuf):
    """
    Return ``(side, m)``: a target's runs, shifted by its cost, merged into ``rbuf[side, :m]``.

    Lexicographic order, duplicates kept (they are dominated when checked).
    """
    ncost = w_vec.shape[0]
    side, m = 0, 0
    first = True
    while r >= 0:
        a, b = runs[1, r], runs[2, r]
        r = runs[0, r]
        if first:
            for j in range(a, b):
                for k in range(ncost):
                    rbuf[0, j - a, k] = w_vec[k, j] + shift[k]
            m = b - a
            first = False
            continue
        src, dst = side, 1 - side
        i, j, o = 0, a, 0
        while i < m or j < b:
            take_i = j >= b
            if i < m and j < b:
                take_i = True
                for k in range(ncost):
                    y = w_vec[k, j] + shift[k]
                    if rbuf[src, i, k] != y:
                        take_i = rbuf[src, i, k] < y
                        break
            if take_i:
                for k in range(ncost):
                    rbuf[dst, o, k] = rbuf[src, i, k]
                i += 1
            else:
                for k in range(ncost):
                    rbuf[dst, o, k] = w_vec[k, j] + shift[k]
                j += 1
            o += 1
        side, m = dst, o
    return side, m


@numba.njit(cache=True, nogil=True, inline='always')
def _dominated(pool, start, size, vec):
    """Return True when a vector of the block is weakly below ``vec`` in every component."""
    ncost = vec.shape[0]
    for i in range(start, start + size):
        ok = True
        for k in range(ncost):
            if pool[i, k] > vec[k]:
                ok = False
                break
        if ok:
            return True
    return False


@numba.njit(cache=True, nogil=True, inline='always')
def _insert(pool, f_start, f_size, f_cap, pool_used, c, vec):
    """Add ``vec`` (not dominated) to the front of cell ``c``, dropping what it makes redundant."""
    ncost = vec.shape[0]
    s, size = f_start[c], f_size[c]
    # Compact away the entries vec makes redundant (order is kept).
    w = s
    for i in range(s, s + size):
        redundant = True
        for k in range(ncost):
            if vec[k] > pool[i, k]:
                redundant = False
                break
        if not redundant:
            if w != i:
                for k in range(ncost):
                    pool[w, k] = pool[i, k]
            w += 1
    size = w - s
    if size == f_cap[c]:
        s = _move_block(pool, f_start, f_cap, pool_used, c, size)
    for k in range(ncost):
        pool[s + size, k] = vec[k]
    f_size[c] = size + 1


@numba.njit(cache=True, nogil=True, inline='always')
def _move_block(pool, f_start, f_cap, pool_used, c, size):
    """Move the full block of cell ``c`` to the end of the pool at twice its capacity."""
    new_cap = max(4, 2 * f_cap[c])
    s, ns = f_start[c], pool_used[0]
    pool_used[0] = ns + new_cap
    for i in range(size):
        for k in range(pool.shape[1]):
            pool[ns + i, k] = pool[s + i, k]
    f_start[c] = ns
    f_cap[c] = new_cap
    return ns


@numba.njit(cache=True, nogil=True)
def reach(free, offset, goals, seen, stack):
    """
    Set ``seen`` on every free cell that a path leads from to one of ``goals`` (a flood).

    ``stack`` has room for every free cell.
    """
    top = 0
    for g in goals:
        if not seen[g]:
            seen[g] = True
            stack[top] = g
            top += 1
    while top > 0:
        top -= 1
        c = stack[top]
        for d in offset:
            p = c + d
            if free[p] and not seen[p]:
                seen[p] = True
                stack[top] = p
                top += 1


@numba.njit(cache=True, nogil=True)
def count_cells(out_cell, flat_of_padded, counts):
    """Add to ``counts[c + 1]`` the labels of flat cell ``c`` in one output chunk."""
    for i in range(out_cell.shape[0]):
        counts[flat_of_padded[out_cell[i]] + 1] += 1


@numba.njit(cache=True, nogil=True)
def scatter(out_cell, out_vec, base, layer_f1, layer_end, li, flat_of_padded, column, row,
            fill):
    """
    Move row ``row`` of one output chunk from settle order to CSR by cell.

    Row 0 is f1 (from the layer table), row ``k`` cost component ``k - 1``.
    Return the layer reached.  Within a cell labels arrive with increasing f1,
    so each cell ends sorted.  One row at a time keeps the write cursors of
    all cells in cache.
    """
    for i in range(out_cell.shape[0]):
        c = flat_of_padded[out_cell[i]]
        p = fill[c]
        fill[c] = p + 1
        if row == 0:
            while base + i >= layer_end[li]:
                li += 1
            column[p] = layer_f1[li]
        else:
            column[p] = out_vec[row - 1, i]
    return li


# -- the two-objective build, on one thread or several ------------------------------------
#
# The rows of the map are cut into stripes, owned in turn by the threads (stripe s by
# thread s % T); a thread settles the labels of its own cells only.  A layer *pulls* its
# candidates from the layers one step length before it (nothing is queued): each thread
# moves its own labels of those layers into its own cells, and the labels of the last
# (first) row of the stripes above (below) its own ones down (up) into them.  Each thread
# keeps the labels of the recent layers in three rings (the inner, first and last rows of
# its stripes); a barrier ends every layer, and the last thread to reach it commits the
# layer and plans the next one (bi_plan).  Every settled label also goes to the stream of
# its stripe (chunks of an arena, where a marker word (-1, layer) opens each layer), which
# bi_assemble turns into the CSR database stripe by stripe.  The database is the same for
# any number of threads: the labels of a cell are what they are, and its CSR row lists
# them by f1, the order in which they are settled.

# Columns of ``info``, one row per padded cell: cost, smallest f2 settled so far (-1 where
# a cell never receives a label), the layer that last touched it, and its stripe * 4 + ring
# in the low CODE_BITS bits, above them the successor hint of its label of the layer being
# settled (in the row that pass 1 reads anyway: a separate array cost a cache miss a label).
I_COST, I_G2, I_STAMP, I_CODE = range(4)
CODE_BITS = 24
CODE_MASK = (1 << CODE_BITS) - 1
# Slots of the control vector of a build (the labels first, as the other state vectors):
# labels, the planned layer (f1, stamp, number), the stop code (RUNNING, DONE, PAUSE or
# what to grow), where to pause, the ring size asked for; per step length, the source layer
# of the planned layer (-1: none) and the first layer that step has not moved yet.
C_LABELS, C_F1, C_LID, C_NL, C_STOP, C_STOP_AT, C_NEED = range(7)
C_SRC, C_HEAD = 8, 12
RUNNING, GROW_ARENA, GROW_LAYERS = -1, 5, 6
# Columns of a thread's status row (one cache line each): labels it settled in the layer,
# the largest f2 it has settled.
S_COUNT, S_MAXF2 = 0, 1
# Columns of a stream's row (one cache line each): first and last chunk, words in the last
# one, layer of its last marker, labels.
B_FIRST, B_LAST, B_FILL, B_LAYER, B_COUNT = range(5)
# Slots of the barrier vector (one cache line each): arrivals, generation, abort flag.
BAR_COUNT, BAR_GEN, BAR_ABORT = 0, 8, 16
# Ring kinds: the inner rows of a thread's stripes, their first rows, their last rows.
RING_INNER, RING_FIRST, RING_LAST = range(3)


@intrinsic
def _atomic_add(typingctx, array, index, value):
    """Add ``value`` to ``array[index]`` (int64) atomically; return the old value."""
    if not (isinstance(array, types.Array) and array.dtype == types.int64):
        return None
    sig = types.int64(array, index, value)

    def codegen(context, builder, signature, args):
        aryty, idxty, valty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        idx = context.cast(builder, args[1], idxty, types.intp)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [idx])
        val = context.cast(builder, args[2], valty, types.int64)
        return builder.atomic_rmw('add', ptr, val, 'seq_cst')
    return sig, codegen


@intrinsic
def _atomic_load(typingctx, array, index):
    """Return ``array[index]`` (int64), loaded atomically with acquire ordering."""
    if not (isinstance(array, types.Array) and array.dtype == types.int64):
        return None
    sig = types.int64(array, index)

    def codegen(context, builder, signature, args):
        aryty, idxty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        idx = context.cast(builder, args[1], idxty, types.intp)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [idx])
        return builder.load_atomic(ptr, 'acquire', 8)
    return sig, codegen


@intrinsic
def _yield_cpu(typingctx):
    """Let another thread run (``sched_yield``; nothing on Windows)."""
    sig = types.int32()

    def codegen(context, builder, signature, args):
        if sys.platform == 'win32':
            return context.get_constant(types.int32, 0)
        ir = cgutils.ir   # llvmlite's, as numba imports it
        fnty = ir.FunctionType(ir.IntType(32), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, 'sched_yield')
        return builder.call(fn, [])
    return sig, codegen


@numba.njit(cache=True, nogil=True, inline='always')
def _settle(t, p, v, hint, layer, info, ring_cell, ring_f2, rpos, arena, chunk_next, bstate,
            alloc):
    """
    Record label ``(p, v)`` of ``layer`` in thread ``t``'s ring and in its stripe's stream.

    The stream gets a marker word first when ``layer`` is new to it, and a new
    chunk of the arena when its last one is full.  The label's word holds
    ``p | hint``: its successor hint, shifted above the cell index (see
    :func:`bi_assemble`).  (No helper calls here: an array passed to a call
    in this loop costs atomic reference counting.)
    """
    code = info[p, I_CODE] & CODE_MASK
    rk, b = code & 3, code >> 2
    pos = rpos[rk]
    k = pos & (ring_cell.shape[2] - 1)
    ring_cell[t, rk, k] = p
    ring_f2[t, rk, k] = v
    rpos[rk] = pos + 1
    first = 1
    if bstate[b, B_LAYER] != layer:
        bstate[b, B_LAYER] = layer
        first = 0
    last, fill = bstate[b, B_LAST], bstate[b, B_FILL]
    for word in range(first, 2):
        if last < 0 or fill == arena.shape[1]:
            ch = _atomic_add(alloc, 0, 1)
            chunk_next[ch] = -1
            if last < 0:
                bstate[b, B_FIRST] = ch
            else:
                chunk_next[last] = ch
            last, fill = ch, 0
            bstate[b, B_LAST] = ch
        if word == 0:
            arena[last, fill, 0] = -1
            arena[last, fill, 1] = layer
        else:
            arena[last, fill, 0] = p | hint
            arena[last, fill, 1] = v
        fill += 1
    bstate[b, B_FILL] = fill
    bstate[b, B_COUNT] += 1


@numba.njit(cache=True, nogil=True)
def bi_seed(goals, info, ring_cell, ring_f2, rtail, ring_end, status, arena, chunk_next,
            bstate, alloc):
    """Settle the goals' labels (f1 = 0, f2 = their cost, no successor) as layer 0."""
    nthr = status.shape[0]
    rpos = np.empty(3, dtype=np.int64)
    for t in range(nthr):
        rpos[:] = rtail[t]
        for g in goals:
            if ((info[g, I_CODE] & CODE_MASK) >> 2) % nthr == t:
                v = info[g, I_COST]
                _settle(t, g, v, 0, 0, info, ring_cell, ring_f2, rpos, arena, chunk_next,
                        bstate, alloc)
                status[t, S_COUNT] += 1
                status[t, S_MAXF2] = max(status[t, S_MAXF2], v)
        rtail[t] = rpos
        ring_end[t, :, 0] = rpos


@numba.njit(cache=True, nogil=True)
def bi_plan(ctrl, qstep, layer_f1, layer_n, status, rtail, ring_end, ring_cap, ncells, nrecv,
            alloc, nchunks, headroom, chunk_words):
    """
    Commit the layer just settled (its labels are counted in ``status``) and plan the next.

    Run by the last thread to reach the barrier, and once after the seed.  A
    layer is recorded when it holds labels; the next one is the smallest
    ``f1 + step`` over the first layer each step has not moved yet.  Sets
    ``ctrl[C_STOP]`` to DONE when nothing is left, or stops the threads before
    that layer when a buffer may be too small for it (GROW_LAYERS, GROW_RING:
    ``ctrl[C_NEED]`` entries, GROW_ARENA) or when the labels have reached
    ``ctrl[C_STOP_AT]`` (PAUSE).
    """
    nthr, nq = status.shape[0], qstep.shape[0]
    total = 0
    for t in range(nthr):
        total += status[t, S_COUNT]
        status[t, S_COUNT] = 0
    nl = ctrl[C_NL]
    if total > 0:
        layer_f1[nl] = ctrl[C_F1]
        layer_n[nl] = total
        nl += 1
        ctrl[C_NL] = nl
        ctrl[C_LABELS] += total
    f1 = -1
    oldest = nl
    for q in range(nq):
        h = ctrl[C_HEAD + q]
        oldest = min(oldest, h)
        if h < nl and (f1 < 0 or layer_f1[h] + qstep[q] < f1):
            f1 = layer_f1[h] + qstep[q]
    if f1 < 0:
        ctrl[C_STOP] = DONE
        return
    sources = 0
    for q in range(nq):
        h = ctrl[C_HEAD + q]
        ctrl[C_SRC + q] = -1
        if h < nl and layer_f1[h] + qstep[q] == f1:
            ctrl[C_SRC + q] = h
            ctrl[C_HEAD + q] = h + 1
            sources += layer_n[h]
    ctrl[C_F1] = f1
    ctrl[C_LID] += 1
    # A layer settles at most one label per cell and eight per source label; the rings
    # keep every layer from the oldest source on.
    need = 0
    for t in range(nthr):
        for k in range(3):
            live = rtail[t, k] - (ring_end[t, k, oldest - 1] if oldest > 0 else 0)
            need = max(need, live + min(ncells[t, k], 8 * sources))
    chunks = alloc[0] + headroom + min(nrecv, 8 * sources) // chunk_words
    if nl + 1 >= layer_f1.shape[0]:
        ctrl[C_STOP] = GROW_LAYERS
    elif need > ring_cap:
        ctrl[C_NEED] = need
        ctrl[C_STOP] = GROW_RING
    elif chunks > nchunks:
        ctrl[C_NEED] = chunks
        ctrl[C_STOP] = GROW_ARENA
    elif ctrl[C_LABELS] >= ctrl[C_STOP_AT]:
        ctrl[C_STOP] = PAUSE


@numba.njit(cache=True, nogil=True)
def bi_layers(t, info, offs, obits, nmoves, qstep, ctrl, bar, layer_f1, layer_n, status,
              ring_cell, ring_f2, rtail, ring_end, ncells, nrecv, touched, arena, hshift,
              chunk_next, bstate, alloc, headroom):
    """
    Settle two-objective layers as thread ``t`` of ``status.shape[0]`` until they all stop.

    ``offs[kind, q, :nmoves[kind, q]]`` are the offsets of the moves of step
    ``qstep[q]`` that a label of ring ``kind`` makes into the thread's cells:
    kinds 0-2 are its own rings (inner, first and last rows), 3 the last-row
    ring of the thread above, 4 the first-row ring of the thread below;
    ``obits`` the bit of the move back (from the receiving cell to the
    source, :mod:`~cellmap_planner.engine.successors`), shifted by
    CODE_BITS.  A cell's label of a layer has as successors the sources
    whose candidate is its f2: the top bits of ``info[p, I_CODE]`` gather
    their moves in pass 1 (reset when f2 drops, added to on a tie), and
    the label's stream word takes them shifted by ``hshift``.  Returns when ``ctrl[C_STOP]`` is no
    longer RUNNING (set by bi_plan) or the driver sets the abort flag.
    """
    nthr, nq = status.shape[0], qstep.shape[0]
    rmask = ring_cell.shape[2] - 1
    kinds = 5 if nthr > 1 else 1
    up, down = (t + nthr - 1) % nthr, (t + 1) % nthr
    rpos = np.empty(3, dtype=np.int64)
    while ctrl[C_STOP] == RUNNING:
        lid, layer = ctrl[C_LID], ctrl[C_NL]
        # Pass 1: the smallest f2 each own cell receives, and the cells it lowers.
        nt = 0
        for q in range(nq):
            src = ctrl[C_SRC + q]
            if src < 0:
                continue
            for kind in range(kinds):
                owner, rk = t, kind
                if kind == 3:
                    owner, rk = up, RING_LAST
                elif kind == 4:
                    owner, rk = down, RING_FIRST
                lo = ring_end[owner, rk, src - 1] if src > 0 else 0
                hi = ring_end[owner, rk, src]
                nm = nmoves[kind, q]
                for i in range(lo, hi):
                    c = ring_cell[owner, rk, i & rmask]
                    v = ring_f2[owner, rk, i & rmask]
                    for j in range(nm):
                        p = c + offs[kind, q, j]
                        nv = v + info[p, I_COST]
                        g2 = info[p, I_G2]
                        if nv <= g2:
                            if nv == g2:
                                # A tie: one more successor if p settles in this layer (an
                                # older f2 leaves bits that a lower f2 resets before p settles).
                                info[p, I_CODE] |= obits[kind, q, j]
                                continue
                            info[p, I_G2] = nv
                            info[p, I_CODE] = (info[p, I_CODE] & CODE_MASK) | obits[kind, q, j]
                            if info[p, I_STAMP] != lid:
                                info[p, I_STAMP] = lid
                                touched[t, nt] = p
                                nt += 1
        # Pass 2: settle one label per lowered cell.
        rpos[:] = rtail[t]
        top = status[t, S_MAXF2]
        for j in range(nt):
            p = touched[t, j]
            v = info[p, I_G2]
            hint = ((info[p, I_CODE] >> CODE_BITS) & 255) << hshift
            _settle(t, p, v, hint, layer, info, ring_cell, ring_f2, rpos, arena, chunk_next,
                    bstate, alloc)
            top = max(top, v)
        rtail[t] = rpos
        ring_end[t, :, layer] = rpos
        status[t, S_COUNT] = nt
        status[t, S_MAXF2] = top
        # The barrier; the last thread to reach it plans the next layer.
        gen = _atomic_load(bar, BAR_GEN)
        if _atomic_add(bar, BAR_COUNT, 1) == nthr - 1:
            bar[BAR_COUNT] = 0
            bi_plan(ctrl, qstep, layer_f1, layer_n, status, rtail, ring_end, rmask + 1, ncells,
                    nrecv, alloc, chunk_next.shape[0], headroom, arena.shape[1])
            _atomic_add(bar, BAR_GEN, 1)
        else:
            spins = 0
            while _atomic_load(bar, BAR_GEN) == gen:
                if _atomic_load(bar, BAR_ABORT) != 0:
                    return
                spins += 1
                if spins > 64:
                    _yield_cpu()


@numba.njit(cache=True, nogil=True)
def bi_assemble(arena, hshift, chunk_next, brow, layer_f1, flat_of_padded, f0, f_end, base,
                offsets, columns, succ, fill, chunks):
    """
    Write the labels of one stripe's stream (flat cells ``f0:f_end``) into the CSR database.

    Its labels take ``columns[:, base:]`` and their successor hints
    ``succ[base:]`` (the bits of a label word from ``hshift`` up, its cell
    below them); sets ``offsets[f0:f_end]``.  A
    cell's labels come in the order they were settled (f1 increasing), so
    each cell ends sorted.  Writes the stream's chunks to ``chunks`` and
    returns their number (the driver gives their memory back).
    """
    k = arena.shape[1]
    ncell = f_end - f0
    fill[:ncell] = 0
    cmask = (1 << hshift) - 1
    nch = 0
    ch = brow[B_FIRST]
    while ch >= 0:
        end = brow[B_FILL] if ch == brow[B_LAST] else k
        for i in range(end):
            a = arena[ch, i, 0]
            if a >= 0:
                fill[flat_of_padded[a & cmask] - f0] += 1
        chunks[nch] = ch
        nch += 1
        ch = chunk_next[ch]
    pos = base
    for i in range(ncell):
        c = fill[i]
        fill[i] = pos
        offsets[f0 + i] = pos
        pos += c
    f1 = 0
    for j in range(nch):
        ch = chunks[j]
        end = brow[B_FILL] if ch == brow[B_LAST] else k
        for i in range(end):
            a = arena[ch, i, 0]
            if a < 0:
                f1 = layer_f1[arena[ch, i, 1]]
            else:
                c = flat_of_padded[a & cmask] - f0
                p = fill[c]
                fill[c] = p + 1
                columns[0, p] = f1
                columns[1, p] = arena[ch, i, 1]
                succ[p] = a >> hshift
    return nch


@numba.njit(cache=True, nogil=True, inline='always')
def first_at(columns, lo, hi, t):
    """Return the first ``j`` in ``[lo, hi)`` with ``columns[0, j] >= t`` (``hi`` if none)."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if columns[0, mid] < t:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, nogil=True, inline='always')
def _find(columns, lo, hi, t1, tcost):
    """Return the index of label ``(t1, *tcost)`` in ``columns[:, lo:hi]``, or -1."""
    nobj = columns.shape[0]
    end = hi
    if nobj == 2:
        lo = first_at(columns, lo, hi, t1)
        if lo < end and columns[0, lo] == t1 and columns[1, lo] == tcost[0]:
            return lo
        return -1
    while lo < hi:
        mid = (lo + hi) >> 1
        less = columns[0, mid] < t1
        if columns[0, mid] == t1:
            less = False
            for k in range(1, nobj):
                a, t = columns[k, mid], tcost[k - 1]
                if a != t:
                    less = a < t
                    break
        if less:
            lo = mid + 1
        else:
            hi = mid
    if lo >= end or columns[0, lo] != t1:
        return -1
    for k in range(1, nobj):
        if columns[k, lo] != tcost[k - 1]:
            return -1
    return lo


@numba.njit(cache=True, nogil=True, inline='always')
def _find_f1(columns, lo, hi, t1):
    """
    Return the label of path length ``t1`` in ``columns[:, lo:hi]``, known to be there.

    Two objectives only (f1 is unique in a cell), for a search that a hint
    says succeeds: a guess by interpolation between the cell's first and
    last f1, then a few steps.  The labels of a cell spread evenly enough
    over their f1 range that this beats a binary search (its dependent
    loads) on Nav2-like costmaps.
    """
    if lo >= hi:
        return -1           # no label there: hints that no build writes
    a = columns[0, lo]
    b = columns[0, hi - 1]
    at = lo
    if b > a:
        at = lo + (t1 - a) * (hi - 1 - lo) // (b - a)
    while at < hi - 1 and columns[0, at] < t1:
        at += 1
    while at > lo and columns[0, at] > t1:
        at -= 1
    return at


# Slots of the state vector of a query walk: next root, nodes, edges, and the sizes
# a GROW_* return asks for.
Q_ROOT, Q_NODES, Q_EDGES, Q_NEED_RING, Q_NEED_NODES, Q_NEED_EDGES = range(6)
# Return code of a query walk that met a hint to no label (a crafted file).
BAD_HINT = 5


@numba.njit(cache=True, nogil=True, inline='always')
def _bi_layer(f1, ri, nn, ne, r, offsets, columns, succ, offset, flat_of_padded, root_ids,
              root_cells, q_cell, q_tag, q_head, q_tail, q_end, qof, mask, stamp, node_at,
              node_id, node_cell, edge_start, edge_dst, root_local, covered):
    """
    Take one layer of a two-objective DAG walk (see dag_run); return ``(ri, nn, ne)``.

    In three passes over the layer, each of independent steps, so that the
    processor overlaps their memory loads: the entries become nodes (a
    label is its cell and f1: one node per cell), the new nodes find their
    labels, then push their successors.  Nodes and edges are numbered as
    one pass would.  ``ri`` is ``-1 - ri`` for a hint to no label.
    """
    nq = q_cell.shape[0]
    layer = nn
    for src in range(nq + 1):
        first, last = (q_head[src], q_end[src]) if src < nq else (0, r)
        for i in range(first, last):
            lab = -1
            if src < nq:
                k = i & mask
                p, tag = q_cell[src, k], q_tag[src, k]
            else:
                lab, p, tag = root_ids[ri], root_cells[ri], -2 - ri
                ri += 1
            if stamp[p] == f1:
                nd = node_at[p]
            else:
                nd = nn
                stamp[p] = f1
                node_at[p] = nn
                node_id[nn] = lab
                node_cell[nn] = p
                covered[p] = True
                nn += 1
            if tag >= 0:
                edge_dst[tag] = nd
            else:
                root_local[-2 - tag] = nd
    for x in range(layer, nn):
        if node_id[x] < 0:
            fp = flat_of_padded[node_cell[x]]
            lab = _find_f1(columns, offsets[fp], offsets[fp + 1], f1)
            if lab < 0 or columns[0, lab] != f1:
                return -1 - ri, nn, ne      # a hint no build writes (a crafted file)
            node_id[x] = lab
    for x in range(layer, nn):
        edge_start[x] = ne
        bits = succ[node_id[x]]
        p = node_cell[x]
        for d in range(8):
            if (bits >> d) & 1:
                q = qof[d]
                k = q_tail[q] & mask
                q_cell[q, k] = p + offset[d]
                q_tag[q, k] = ne
                q_tail[q] += 1
                ne += 1
    return ri, nn, ne


@numba.njit(cache=True, nogil=True)
def dag_run(st, offsets, columns, succ, cost, offset, step, qof, qstep, flat_of_padded,
            root_ids, root_cells, q_id, q_cell, q_tag, q_head, q_tail, run_f1, run_end, r_head,
            r_tail, stamp, node_at, node_id, node_cell, node_chain, edge_start, edge_dst,
            root_local, tcost, covered):
    """
    Walk the DAG of optimal labels from the roots in one pass, numbering nodes as they come.

    Roots must be sorted by f1 descending.  Layers are taken in decreasing
    f1 (an edge lowers f1 by a step length), so every node is created and
    expanded once, after all its predecessors: nodes are numbered in a
    topological order, the order in which the layer's entries arrive (no
    sort).  A label reached twice in a layer is found again through its
    cell: ``stamp[p]`` is the last f1 that created a node on padded cell
    ``p``, ``node_at[p]`` that node, ``node_chain`` the previous node of the
    same cell and f1 (three or more objectives only: two objectives have one
    label per cell and f1).  Node ``i`` (label ``node_id[i]``) has the edges
    ``edge_start[i]:edge_start[i + 1]`` (in motion order) to the nodes
    ``edge_dst``; ``covered[p]`` is set on the cell of every node.  The
    moves of a node's edges are the bits of its label's successor hint
    ``succ`` (:mod:`~cellmap_planner.engine.successors`): only those
    neighbours are searched, and each search finds its label.  With two
    objectives a label is its cell and f1: entries are pushed without their
    label (``q_id`` unused), which is searched once, when its node is made
    (half the searches: most nodes are reached through two edges or more),
    one layer in passes (:func:`_bi_layer`).
    Returns GROW_RING or GROW_OUT (state kept, nothing done) when a buffer
    may be too small for the next layer, BAD_HINT for a hint to no label (a
    crafted file), DONE at the end.
    """
    nq, cap = q_id.shape
    mask = cap - 1
    ncost = cost.shape[0]
    two = columns.shape[0] == 2
    nroots = root_ids.shape[0]
    ri, nn, ne = st[Q_ROOT], st[Q_NODES], st[Q_EDGES]
    q_end = np.empty(nq, dtype=np.int64)
    tail0 = np.empty(nq, dtype=np.int64)
    run_next = np.empty(nq, dtype=np.int64)
    code = DONE
    while True:
        f1, m = _next_layer(run_f1, run_end, r_head, r_tail, q_head, q_end, False)
        if ri < nroots and columns[0, root_ids[ri]] > f1:
            f1 = columns[0, root_ids[ri]]
            m = 0
            for q in range(nq):
                q_end[q] = q_head[q]
        if f1 < 0:
            break
        r = 0
        while ri + r < nroots and columns[0, root_ids[ri + r]] == f1:
            r += 1
        m += r
        need = 0
        full = False
        for q in range(nq):
            need = max(need, q_tail[q] - q_head[q] + 8 * m)
            full = full or r_tail[q] - r_head[q] + 1 > run_f1.shape[1]
        if need > cap or full:
            st[Q_NEED_RING] = need
            code = GROW_RING
            break
        if nn + m + 1 > node_cell.shape[0] or ne + 8 * m > edge_dst.shape[0]:
            st[Q_NEED_NODES] = nn + m + 1
            st[Q_NEED_EDGES] = ne + 8 * m
            code = GROW_OUT
            break
        for q in range(nq):
            tail0[q] = q_tail[q]
            run_next[q] = f1 - qstep[q]
        if two:
            ri, nn, ne = _bi_layer(f1, ri, nn, ne, r, offsets, columns, succ, offset,
                                   flat_of_padded, root_ids, root_cells, q_cell, q_tag,
                                   q_head, q_tail, q_end, qof, mask, stamp, node_at, node_id,
                                   node_cell, edge_start, edge_dst, root_local, covered)
            if ri < 0:
                st[Q_ROOT], st[Q_NODES], st[Q_EDGES] = -1 - ri, nn, ne
                return BAD_HINT
            _take_layer(r_head, q_head, q_end)
            _close_runs(run_f1, run_end, r_tail, q_tail, tail0, run_next)
            continue
        # Three or more objectives: the layer's entries straight from the queues (pushes go to
        # later layers, and the room check keeps them clear of the entries read here), then
        # its roots.
        for src in range(nq + 1):
            first, last = (q_head[src], q_end[src]) if src < nq else (0, r)
            for i in range(first, last):
                if src < nq:
                    k = i & mask
                    lab, p, tag = q_id[src, k], q_cell[src, k], q_tag[src, k]
                else:
                    lab, p, tag = root_ids[ri], root_cells[ri], -2 - ri
                    ri += 1
                nd = -1
                if stamp[p] == f1:
                    x = node_at[p]
                    while x >= 0 and nd < 0:
                        if node_id[x] == lab:
                            nd = x
                        x = node_chain[x]
                if nd < 0:
                    nd = nn
                    node_chain[nn] = node_at[p] if stamp[p] == f1 else -1
                    stamp[p] = f1
                    node_at[p] = nn
                    node_id[nn] = lab
                    node_cell[nn] = p
                    edge_start[nn] = ne
                    covered[p] = True
                    nn += 1
                    bits = succ[lab]
                    if bits != 0:
                        for a in range(ncost):
                            tcost[a] = columns[a + 1, lab] - cost[a, p]
                    for d in range(8):
                        if (bits >> d) & 1:
                            to = p + offset[d]
                            fp = flat_of_padded[to]
                            found = _find(columns, offsets[fp], offsets[fp + 1], f1 - step[d],
                                          tcost)
                            if found < 0:   # a hint no build writes (a crafted file)
                                st[Q_ROOT], st[Q_NODES], st[Q_EDGES] = ri, nn, ne
                                return BAD_HINT
                            q = qof[d]
                            k = q_tail[q] & mask
                            q_id[q, k] = found
                            q_cell[q, k] = to
                            q_tag[q, k] = ne
                            q_tail[q] += 1
                            ne += 1
                if tag >= 0:
                    edge_dst[tag] = nd
                else:
                    root_local[-2 - tag] = nd
        _take_layer(r_head, q_head, q_end)
        _close_runs(run_f1, run_end, r_tail, q_tail, tail0, run_next)
    st[Q_ROOT], st[Q_NODES], st[Q_EDGES] = ri, nn, ne
    edge_start[nn] = ne
    return code


@numba.njit(cache=True, nogil=True)
def count_paths(node_cell, is_goal, edge_start, edge_dst, want, n_want):
    """
    Count the paths below every node exactly, in multi-limb unsigned integers.

    Nodes are counted in reverse topological order (every edge goes to a
    later node): a goal node counts 1 path, any other node the sum of its
    successors' counts (0 without successors).  A count is little-endian
    uint64 limbs, as many as it uses: a node copies its first successor's
    limbs and adds the others one by one, carrying into at most one more
    limb than its widest successor.  Only the counts of the last ``reach``
    nodes can still be read (``reach``: the longest edge, in node numbers),
    so they live in a ring of limbs that stays in cache, grown when a node
    would overwrite a live count.  ``want[i]`` is the output slot of node
    ``i`` (-1: not asked); returns ``(start, limbs, used)``: slot ``k``'s
    count is ``limbs[start[k]:start[k] + used[k]]`` (the highest limb is
    non-zero, or the count is 0 in one limb).
    """
    n = node_cell.shape[0]
    reach = 1
    for i in range(n):
        for e in range(edge_start[i], edge_start[i + 1]):
            reach = max(reach, edge_dst[e] - i)
    cap = 1 << 12
    ring = np.empty(cap, dtype=np.uint64)
    pos = np.empty(n, dtype=np.int64)
    used = np.empty(n, dtype=np.int32)
    out_start = np.zeros(n_want, dtype=np.int64)
    out_used = np.ones(n_want, dtype=np.int64)
    out = np.zeros(max(16, 4 * n_want), dtype=np.uint64)
    out_top = 0
    zero, one = np.uint64(0), np.uint64(1)
    top = 0
    for i in range(n - 1, -1, -1):
        e0, e1 = edge_start[i], edge_start[i + 1]
        wide = 0
        for e in range(e0, e1):
            wide = max(wide, used[edge_dst[e]])
        # The live counts: nodes i + 1 .. i + reach, from the oldest one's limbs to top.
        low = pos[i + reach] if i + reach < n else 0
        if top + wide + 1 - low > cap:
            new_cap = cap
            while top + wide + 1 - low > new_cap:
                new_cap *= 2
            bigger = np.empty(new_cap, dtype=np.uint64)
            for v in range(low, top):
                bigger[v & (new_cap - 1)] = ring[v & (cap - 1)]
            ring, cap = bigger, new_cap
        mask = cap - 1
        s = top
        pos[i] = s
        if is_goal[node_cell[i]] or e0 == e1:
            ring[s & mask] = one if is_goal[node_cell[i]] else zero
            w = 1
        else:
            j = edge_dst[e0]
            a, w = pos[j], used[j]
            for k in range(w):
                ring[(s + k) & mask] = ring[(a + k) & mask]
            for e in range(e0 + 1, e1):
                j = edge_dst[e]
                a, u = pos[j], used[j]
                for k in range(w, u):
                    ring[(s + k) & mask] = zero
                w = max(w, u)
                carry = zero
                for k in range(u):
                    y = ring[(s + k) & mask]
                    z = y + ring[(a + k) & mask]
                    c = z < y
                    z2 = z + carry
                    carry = np.uint64(c | (z2 < z))
                    ring[(s + k) & mask] = z2
                k = u
                while carry != zero and k < w:
                    z = ring[(s + k) & mask] + one
                    ring[(s + k) & mask] = z
                    carry = one if z == zero else zero
                    k += 1
                if carry != zero:
                    ring[(s + w) & mask] = one
                    w += 1
        used[i] = w
        top += w
        slot = want[i]
        if slot >= 0:
            if out_top + w > out.shape[0]:
                bigger = np.zeros(max(2 * out.shape[0], out_top + w), dtype=np.uint64)
                bigger[:out_top] = out[:out_top]
                out = bigger
            for k in range(w):
                out[out_top + k] = ring[(s + k) & mask]
            out_start[slot] = out_top
            out_used[slot] = w
            out_top += w
    return out_start, out[:out_top], out_used


@numba.njit(cache=True, nogil=True)
def walk(edge_start, edge_dst, node_cell, starts):
    """Follow the first edge of every node from each start node; return (cells, ends)."""
    total = 0
    for s in starts:
        i = s
        total += 1
        while edge_start[i] < edge_start[i + 1]:
            i = edge_dst[edge_start[i]]
            total += 1
    cells = np.empty(total, dtype=np.int64)
    ends = np.empty(starts.shape[0], dtype=np.int64)
    k = 0
    for r in range(starts.shape[0]):
        i = starts[r]
        cells[k] = node_cell[i]
        k += 1
        while edge_start[i] < edge_start[i + 1]:
            i = edge_dst[edge_start[i]]
            cells[k] = node_cell[i]
            k += 1
        ends[r] = k
    return cells, ends


# Fibonacci hashing of label ids into the route walk's memo (2 ** 64 / golden ratio).
_FIB = np.uint64(0x9E3779B97F4A7C15)


@numba.njit(cache=True, nogil=True)
def route_walk(st, offsets, columns, succ, cost, offset, step, first_move, padded_width,
               flat_of_padded, root_ids, root_cells, base, hkey, hpos, hroute, hbits):
    """
    Walk one route from each root label along its first successor hint, without the DAG.

    The same route as the first edges of the DAG: from label ``(f1, *c)`` on
    padded cell ``p``, the move ``d = first_move[succ[label]]`` (the lowest
    bit of its hint: the first move in motion order to a successor) and the
    label ``(f1 - step[d], *(c - cost[:, p]))`` of that neighbour, down to a
    goal label (hint 0).  Returns ``(cells, ends)``: the ``(row, col)`` of
    the routes one after the other, route ``r`` ending at ``ends[r]``.

    The routes advance in turn, one step each (their label searches are
    independent, so the processor overlaps their memory loads, which bound
    a walk of one route at a time).  Route ``r`` writes its own cells into
    ``cells[base[r]:base[r + 1]]`` (room for every cell a route of its
    length can have: ``f1 // min(step) + 1``).  The walk from a label is
    always the same, so routes that meet share their rest: a hash table of
    ``2 ** hbits`` slots (``hkey`` zero, label + 1 once used) maps each
    walked label to its position ``hpos`` in the cells of route ``hroute``;
    a route reaching such a label stops there and links to it, and the
    routes are put together from their own cells and the links at the end.
    When the table is three quarters full (``st[0] = 1``: the driver walks
    again with a larger one) or a route passes its room (``st[0] = 2``:
    hints that no build writes, which may lead in a circle) the walk stops.
    """
    nr = root_ids.shape[0]
    ncost = cost.shape[0]
    tcost = np.empty(ncost, dtype=np.int64)
    cells = np.empty((base[nr], 2), dtype=np.int64)
    lab = root_ids.copy()
    cell = root_cells.copy()
    k = base[:nr].copy()
    own_end = np.empty(nr, dtype=np.int64)
    link = np.full(nr, -1, dtype=np.int64)
    link_pos = np.zeros(nr, dtype=np.int64)
    active = np.arange(nr)
    n_active = nr
    hmask = hkey.shape[0] - 1
    room = hkey.shape[0] - hkey.shape[0] // 4
    shift = np.uint64(64 - hbits)
    while n_active > 0:
        i = 0
        while i < n_active:
            r = active[i]
            x, p = lab[r], cell[r]
            h = np.int64((np.uint64(x) * _FIB) >> shift)
            while hkey[h] != 0 and hkey[h] != x + 1:
                h = (h + 1) & hmask
            done = hkey[h] != 0
            if done:
                if hroute[h] == r:
                    st[0] = 2           # back on its own cells: crafted hints in a circle
                    return cells[:0], own_end
                link[r] = hroute[h]
                link_pos[r] = hpos[h]
            else:
                room -= 1
                if room < 0:
                    st[0] = 1
                    return cells[:0], own_end
                if k[r] >= base[r + 1]:
                    st[0] = 2
                    return cells[:0], own_end
                hkey[h] = x + 1
                hpos[h] = k[r]
                hroute[h] = r
                cells[k[r], 0] = p // padded_width - 1
                cells[k[r], 1] = p % padded_width - 1
                k[r] += 1
                bits = succ[x]
                done = bits == 0
                if not done:
                    d = first_move[bits]
                    f1 = columns[0, x] - step[d]
                    for a in range(ncost):
                        tcost[a] = columns[a + 1, x] - cost[a, p]
                    p = p + offset[d]
                    fp = flat_of_padded[p]
                    if ncost == 1:
                        x = _find_f1(columns, offsets[fp], offsets[fp + 1], f1)
                        if x >= 0 and columns[0, x] != f1:
                            x = -1
                    else:
                        x = _find(columns, offsets[fp], offsets[fp + 1], f1, tcost)
                    if x < 0:
                        st[0] = 2       # a hint no build writes (a crafted file)
                        return cells[:0], own_end
                    lab[r], cell[r] = x, p
            if done:
                own_end[r] = k[r]
                n_active -= 1
                active[i] = active[n_active]
            else:
                i += 1
    # Route r: its own cells, then those of the route it met from the meeting point on, ...
    ends = np.empty(nr, dtype=np.int64)
    total = 0
    for r in range(nr):
        q, a = r, base[r]
        while q >= 0:
            total += own_end[q] - a
            q, a = link[q], link_pos[q]
            if total > base[nr]:
                st[0] = 2               # routes linked in a circle: crafted hints
                return cells[:0], own_end
        ends[r] = total
    out = np.empty((total, 2), dtype=np.int64)
    j = 0
    for r in range(nr):
        q, a = r, base[r]
        while q >= 0:
            for i in range(a, own_end[q]):
                out[j, 0] = cells[i, 0]
                out[j, 1] = cells[i, 1]
                j += 1
            q, a = link[q], link_pos[q]
    return out, ends


@numba.njit(cache=True, nogil=True)
def successor_bits(offsets, columns, free, is_goal, cost, offset, step, flat_of_padded, cells,
                   out):
    """
    Set ``out`` to the successor hints of the labels of the padded ``cells``.

    The hint of a label ``(n, v)`` has bit ``d`` when ``n`` is no goal and
    the free neighbour ``m = n + offset[d]`` stores ``v - (step[d],
    cost[:, n])`` (see :mod:`~cellmap_planner.engine.successors`).  The
    targets of a cell's labels through one move are in the lexicographic
    order of the labels, as are the labels of ``m``: one merge per move.
    """
    nobj = columns.shape[0]
    for ci in range(cells.shape[0]):
        p = cells[ci]
        f = flat_of_padded[p]
        a, b = offsets[f], offsets[f + 1]
        for i in range(a, b):
            out[i] = 0
        if is_goal[p] or a == b:
            continue
        for d in range(8):
            to = p + offset[d]
            if not free[to]:
                continue
            fq = flat_of_padded[to]
            j, hi = offsets[fq], offsets[fq + 1]
            bit = np.uint8(1 << d)
            s = step[d]
            for i in range(a, b):
                # Advance j to the first label of m not below the target, then compare.
                order = -1
                while j < hi:
                    order = 0
                    for k in range(nobj):
                        x = columns[k, j]
                        y = columns[k, i] - (s if k == 0 else cost[k - 1, p])
                        if x != y:
                            order = -1 if x < y else 1
                            break
                    if order >= 0:
                        break
                    j += 1
                if j == hi:
                    break
                if order == 0:
                    out[i] |= bit
