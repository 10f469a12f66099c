"""
Compiled (numba) kernels of the build and of the queries.

Imported only when numba imports; :mod:`cellmap_planner.engine.compiled`
says so, and the package uses the numpy engine otherwise.  The kernels
compute exactly what the numpy ones do (the tests require identical
databases); they only replace numpy batches by loops.

Candidates wait in one FIFO queue per distinct step length (two: straight
and diagonal): a label of path length f1 pushes its moves with f1 + step,
and layers are taken in increasing f1 (decreasing in the query walk), so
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

import numba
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


@numba.njit(cache=True, nogil=True, inline='always')
def _room(st, q_head, q_tail, cap, r_head, r_tail, rcap, m, out_need, out_size, nl,
          layer_size):
    """
    Return DONE when the buffers can take the worst case of a layer of ``m`` candidates.

    Otherwise return GROW_RING (queues or runs, ``st[NEED]`` entries) or GROW_OUT
    (``st[NEED]`` labels): a layer pushes at most 8 moves per candidate into a queue,
    one run per queue, and settles at most ``m`` labels.
    """
    need = 0
    full = False
    for q in range(q_head.shape[0]):
        need = max(need, q_tail[q] - q_head[q] + 8 * m)
        full = full or r_tail[q] - r_head[q] + 1 > rcap
    if need > cap or full:
        st[NEED] = need
        return GROW_RING
    if out_need > out_size or nl >= layer_size:
        st[NEED] = m
        return GROW_OUT
    return DONE


@numba.njit(cache=True, nogil=True)
def bi_run(st, g2min, cost, offset, step, qof, qstep, q_cell, q_f2, q_head, q_tail, run_f1,
           run_end, r_head, r_tail, stamp, touched, out_cell, out_f2, base, layer_f1,
           layer_end, pause):
    """
    Settle bi-objective layers until done, a buffer is full or ``pause`` labels are added.

    Move ``d`` goes to queue ``qof[d]`` of step length ``qstep[qof[d]]``.
    Settled labels go to the output chunk ``out_cell, out_f2``, whose first
    entry is label number ``base``.
    """
    nq, cap = q_cell.shape
    mask = cap - 1
    n, nl, lid = st[LABELS], st[LAYERS], st[STAMP]
    stop = n + pause
    q_end = np.empty(nq, dtype=np.int64)
    tail0 = np.empty(nq, dtype=np.int64)
    run_next = np.empty(nq, dtype=np.int64)
    code = DONE
    while True:
        f1, m = _next_layer(run_f1, run_end, r_head, r_tail, q_head, q_end, True)
        if f1 < 0:
            break
        code = _room(st, q_head, q_tail, cap, r_head, r_tail, run_f1.shape[1], m,
                     n - base + m, out_cell.shape[0], nl, layer_f1.shape[0])
        if code != DONE:
            break
        lid += 1
        # Pass 1: the smallest f2 per cell among the live candidates of the layer.
        nt = 0
        for q in range(nq):
            for i in range(q_head[q], q_end[q]):
                c = q_cell[q, i & mask]
                v = q_f2[q, i & mask]
                if v < g2min[c]:
                    g2min[c] = v
                    if stamp[c] != lid:
                        stamp[c] = lid
                        touched[nt] = c
                        nt += 1
        _take_layer(r_head, q_head, q_end)
        if nt == 0:
            continue
        # Pass 2: settle one label per touched cell and push its moves.
        for q in range(nq):
            tail0[q] = q_tail[q]
            run_next[q] = f1 + qstep[q]
        for j in range(nt):
            c = touched[j]
            v = g2min[c]
            out_cell[n - base] = c
            out_f2[n - base] = v
            n += 1
            for d in range(8):
                p = c + offset[d]
                nv = v + cost[p]
                if nv < g2min[p]:
                    q = qof[d]
                    k = q_tail[q] & mask
                    q_cell[q, k] = p
                    q_f2[q, k] = nv
                    q_tail[q] += 1
        _close_runs(run_f1, run_end, r_tail, q_tail, tail0, run_next)
        layer_f1[nl] = f1
        layer_end[nl] = n
        nl += 1
        if n >= stop:
            code = PAUSE
            break
    st[LABELS], st[LAYERS], st[STAMP] = n, nl, lid
    return code


@numba.njit(cache=True, nogil=True)
def multi_run(st, cost, offset, step, qof, qstep, receives, q_cell, q_vec, q_head, q_tail,
              run_f1, run_end, r_head, r_tail, f_start, f_size, f_cap, pool, pool_used,
              out_cell, out_vec, base, layer_f1, layer_end, pause):
    """
    Settle layers of three or more objectives (see :func:`bi_run`).

    ``pool`` holds, per cell, its truncated front (the cost components of
    the settled labels minus those weakly dominated by a later one) in a
    block ``pool[f_start[c] : f_start[c] + f_cap[c]]`` of which ``f_size[c]``
    rows are used.  A full block moves to the end of the pool at twice the
    size; the driver grows the pool when a layer could pass its end.
    For two cost components a block is kept sorted by the first one (the
    second then decreases), so a dominance check is one binary search.
    """
    nq, cap = q_cell.shape
    mask = cap - 1
    ncost = q_vec.shape[2]
    n, nl = st[LABELS], st[LAYERS]
    stop = n + pause
    q_end = np.empty(nq, dtype=np.int64)
    tail0 = np.empty(nq, dtype=np.int64)
    run_next = np.empty(nq, dtype=np.int64)
    code = DONE
    while True:
        f1, m = _next_layer(run_f1, run_end, r_head, r_tail, q_head, q_end, True)
        if f1 < 0:
            break
        code = _room(st, q_head, q_tail, cap, r_head, r_tail, run_f1.shape[1], m,
                     n - base + m, out_cell.shape[0], nl, layer_f1.shape[0])
        if code != DONE:
            break
        # The layer's queue slots, in lexicographic order of (cell, costs): a candidate
        # can then only be dominated by an earlier one or by a label of an earlier layer.
        slot_q = np.empty(m, dtype=np.int64)
        slot_i = np.empty(m, dtype=np.int64)
        j = 0
        for q in range(nq):
            for i in range(q_head[q], q_end[q]):
                slot_q[j] = q
                slot_i[j] = i & mask
                j += 1
        order = _layer_order(q_cell, q_vec, slot_q, slot_i)
        # Pool rows the layer may take: a cell receiving j candidates doubles its block
        # (see _insert) until it could hold f_size + j vectors.
        need = pool_used[0]
        i = 0
        while i < m:
            c = q_cell[slot_q[order[i]], slot_i[order[i]]]
            j = i
            while j < m and q_cell[slot_q[order[j]], slot_i[order[j]]] == c:
                j += 1
            size_cap = f_cap[c]
            while f_size[c] + (j - i) > size_cap:
                size_cap = max(4, 2 * size_cap)
                need += size_cap
            i = j
        if need > pool.shape[0]:
            st[NEED] = need
            code = GROW_POOL
            break
        start_n = n
        for i in range(m):
            q, k = slot_q[order[i]], slot_i[order[i]]
            c = q_cell[q, k]
            vec = q_vec[q, k]
            if _dominated(pool, f_start[c], f_size[c], vec):
                continue
            _insert(pool, f_start, f_size, f_cap, pool_used, c, vec)
            out_cell[n - base] = c
            for a in range(ncost):
                out_vec[a, n - base] = vec[a]
            n += 1
        _take_layer(r_head, q_head, q_end)
        if n == start_n:
            continue
        for q in range(nq):
            tail0[q] = q_tail[q]
            run_next[q] = f1 + qstep[q]
        for j in range(start_n - base, n - base):
            c = out_cell[j]
            for d in range(8):
                p = c + offset[d]
                if not receives[p]:
                    continue
                q = qof[d]
                k = q_tail[q] & mask
                for a in range(ncost):
                    q_vec[q, k, a] = out_vec[a, j] + cost[a, p]
                if _dominated(pool, f_start[p], f_size[p], q_vec[q, k]):
                    continue
                q_cell[q, k] = p
                q_tail[q] += 1
        _close_runs(run_f1, run_end, r_tail, q_tail, tail0, run_next)
        layer_f1[nl] = f1
        layer_end[nl] = n
        nl += 1
        if n >= stop:
            code = PAUSE
            break
    st[LABELS], st[LAYERS] = n, nl
    return code


@numba.njit(cache=True, nogil=True)
def _layer_order(q_cell, q_vec, slot_q, slot_i):
    """
    Return the order of a layer's slots by (cell, cost components), lexicographic.

    Equal keys are equal candidates, so their order does not matter.  When the
    cell and the components' ranges in the layer fit one int64 key, one sort
    does it; otherwise one stable sort per component, then by cell.
    """
    m = slot_q.shape[0]
    ncost = q_vec.shape[2]
    if m == 0:
        return np.arange(0)
    keys = np.empty(m, dtype=np.int64)
    lo = np.empty(ncost, dtype=np.int64)
    hi = np.empty(ncost, dtype=np.int64)
    for k in range(ncost):
        lo[k] = q_vec[slot_q[0], slot_i[0], k]
        hi[k] = lo[k]
    top = 0
    for i in range(m):
        q, s = slot_q[i], slot_i[i]
        if q_cell[q, s] > top:
            top = q_cell[q, s]
        for k in range(ncost):
            v = q_vec[q, s, k]
            if v < lo[k]:
                lo[k] = v
            elif v > hi[k]:
                hi[k] = v
    span = float(top) + 1.0
    for k in range(ncost):
        span *= float(hi[k] - lo[k] + 1)
    if span < 4.0e18:
        for i in range(m):
            q, s = slot_q[i], slot_i[i]
            key = np.int64(q_cell[q, s])
            for k in range(ncost):
                key = key * (hi[k] - lo[k] + 1) + (q_vec[q, s, k] - lo[k])
            keys[i] = key
        return np.argsort(keys)
    order = np.arange(m)
    for k in range(ncost - 1, -1, -1):
        for i in range(m):
            keys[i] = q_vec[slot_q[order[i]], slot_i[order[i]], k]
        order = order[np.argsort(keys, kind='mergesort')]
    for i in range(m):
        keys[i] = q_cell[slot_q[order[i]], slot_i[order[i]]]
    return order[np.argsort(keys, kind='mergesort')]


@numba.njit(cache=True, nogil=True, inline='always')
def _dominated(pool, start, size, vec):
    """Return True when a vector of the block is weakly below ``vec`` in every component."""
    ncost = vec.shape[0]
    if size == 0:
        return False
    if ncost == 2:
        # Sorted by component 0 ascending (component 1 descending): only the last
        # entry whose component 0 is <= vec[0] can dominate.
        lo, hi = start, start + size
        while lo < hi:
            mid = (lo + hi) >> 1
            if pool[mid, 0] <= vec[0]:
                lo = mid + 1
            else:
                hi = mid
        return lo > start and pool[lo - 1, 1] <= vec[1]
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
    if ncost == 2:
        # Staircase: the vectors vec weakly dominates are the run from the first one
        # with component 0 >= vec[0] while component 1 >= vec[1].
        lo, hi = s, s + size
        while lo < hi:
            mid = (lo + hi) >> 1
            if pool[mid, 0] < vec[0]:
                lo = mid + 1
            else:
                hi = mid
        end = lo
        while end < s + size and pool[end, 1] >= vec[1]:
            end += 1
        gone = end - lo
        if gone == 0 and size == f_cap[c]:
            old = s
            s = _move_block(pool, f_start, f_cap, pool_used, c, size)
            lo = s + (lo - old)
        tail = s + size
        if gone == 0:
            # Open one row at lo.
            for i in range(tail, lo, -1):
                pool[i, 0] = pool[i - 1, 0]
                pool[i, 1] = pool[i - 1, 1]
        elif gone > 1:
            # Close gone - 1 rows after lo.
            for i in range(end, tail):
                pool[i - gone + 1, 0] = pool[i, 0]
                pool[i - gone + 1, 1] = pool[i, 1]
        pool[lo, 0] = vec[0]
        pool[lo, 1] = vec[1]
        f_size[c] = size + 1 - gone
        return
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


@numba.njit(cache=True, nogil=True, inline='always')
def _find(columns, lo, hi, t1, tcost):
    """Return the index of label ``(t1, *tcost)`` in ``columns[:, lo:hi]``, or -1."""
    nobj = columns.shape[0]
    end = hi
    if nobj == 2:
        while lo < hi:
            mid = (lo + hi) >> 1
            if columns[0, mid] < t1:
                lo = mid + 1
            else:
                hi = mid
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


# Slots of the state vector of a query walk: next root, nodes, edges, and the sizes
# a GROW_* return asks for.
Q_ROOT, Q_NODES, Q_EDGES, Q_NEED_RING, Q_NEED_NODES, Q_NEED_EDGES = range(6)


@numba.njit(cache=True, nogil=True)
def dag_run(st, offsets, columns, free, is_goal, cost, offset, step, qof, qstep,
            flat_of_padded, root_ids, root_cells, q_id, q_cell, q_tag, q_head, q_tail, run_f1,
            run_end, r_head, r_tail, stamp, node_at, cursor, node_id, node_cell, node_chain,
            edge_start, edge_dst, root_local, tcost, covered):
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
    ``edge_dst``; ``covered[p]`` is set on the cell of every node.  With two
    objectives the nodes of a cell come in decreasing f1, so the successor
    through move ``d`` of the next node of cell ``p`` is never above
    ``cursor[p, d]``, where the search for the previous one stopped: a merge
    that steps down from there (set up when ``p`` gets its first node).  Returns
    GROW_RING or GROW_OUT (state kept, nothing done) when a buffer may be
    too small for the next layer, DONE at the end.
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
        # The layer's entries straight from the queues (pushes go to later layers, and the
        # room check keeps them clear of the entries read here), then its roots.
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
                    if two:
                        nd = x
                    while x >= 0 and nd < 0:
                        if node_id[x] == lab:
                            nd = x
                        x = node_chain[x]
                if nd < 0:
                    nd = nn
                    if not two:
                        node_chain[nn] = node_at[p] if stamp[p] == f1 else -1
                    fresh = stamp[p] < 0
                    stamp[p] = f1
                    node_at[p] = nn
                    node_id[nn] = lab
                    node_cell[nn] = p
                    edge_start[nn] = ne
                    covered[p] = True
                    nn += 1
                    live = not is_goal[p]
                    for a in range(ncost):
                        tcost[a] = columns[a + 1, lab] - cost[a, p]
                        live = live and tcost[a] >= 0
                    if live:
                        for d in range(8):
                            to = p + offset[d]
                            t1 = f1 - step[d]
                            if not free[to] or t1 < 0:
                                continue
                            fp = flat_of_padded[to]
                            lo, hi = offsets[fp], offsets[fp + 1]
                            if lo == hi:
                                continue
                            if two:
                                # The nodes of one cell come in decreasing f1: the answer
                                # for (p, d) only moves down the labels of ``to``.
                                at = hi - 1 if fresh else cursor[p, d]
                                while at >= lo and columns[0, at] > t1:
                                    at -= 1
                                cursor[p, d] = at
                                if at < lo or columns[0, at] != t1 or columns[1, at] != tcost[0]:
                                    continue
                                found = at
                            else:
                                found = _find(columns, lo, hi, t1, tcost)
                                if found < 0:
                                    continue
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


@numba.njit(cache=True, nogil=True)
def route_walk(offsets, columns, free, is_goal, cost, offset, step, flat_of_padded, root_ids,
               root_cells, cap, memo_lab, memo_pos, memo_route):
    """
    Walk one route from each root label along its first successor, without the DAG.

    The same route as the first edges of the DAG: from label ``(f1, *c)`` on
    padded cell ``p``, the first move ``d`` (motion order) whose cell stores
    ``(f1 - step[d], *(c - cost[:, p]))``, down to a goal.  Returns
    ``(cells, ends)`` as :func:`walk` does.  ``cap`` must hold every route
    (a route of length f1 has at most ``f1 // min(step) + 1`` cells); the
    ends of routes that would not fit stay -1.  The walk from a label is
    always the same, so routes that meet share their rest: ``memo_lab[p]``
    (-1 at first) is the last label walked on padded cell ``p``, at
    position ``memo_pos[p]`` of route ``memo_route[p]``, whose rest a later
    route reaching that label copies instead of searching again.
    """
    ncost = cost.shape[0]
    tcost = np.empty(ncost, dtype=np.int64)
    cells = np.empty(cap, dtype=np.int64)
    ends = np.full(root_ids.shape[0], -1, dtype=np.int64)
    k = 0
    for r in range(root_ids.shape[0]):
        lab, p = root_ids[r], root_cells[r]
        while True:
            if memo_lab[p] == lab:
                a, b = memo_pos[p], ends[memo_route[p]]
                if k + b - a > cap:
                    return cells, ends
                for i in range(a, b):
                    cells[k] = cells[i]
                    k += 1
                break
            if k >= cap:
                return cells, ends
            memo_lab[p] = lab
            memo_pos[p] = k
            memo_route[p] = r
            cells[k] = p
            k += 1
            if is_goal[p]:
                break
            f1 = columns[0, lab]
            live = True
            for a in range(ncost):
                tcost[a] = columns[a + 1, lab] - cost[a, p]
                live = live and tcost[a] >= 0
            nxt = -1
            if live:
                for d in range(8):
                    to = p + offset[d]
                    t1 = f1 - step[d]
                    if not free[to] or t1 < 0:
                        continue
                    fp = flat_of_padded[to]
                    nxt = _find(columns, offsets[fp], offsets[fp + 1], t1, tcost)
                    if nxt >= 0:
                        p = to
                        break
            if nxt < 0:
                break
            lab = nxt
        ends[r] = k
    return cells, ends
