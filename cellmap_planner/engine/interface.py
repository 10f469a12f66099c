"""
The interface both kernel families implement (numpy and numba).

An engine builds the CSR label store of a graph with its successor hints
(:mod:`.successors`) and answers the steps of a query on it: explore the
DAG of optimal labels below some roots, count its paths, walk one route per
root; :meth:`Engine.answer` does what a query asks of those in one go (an
engine may fuse the steps).  Engines compute identical
results (the tests compare them); the database facade validates, stores
and delegates, and never asks which engine it holds.
"""

import abc

import numpy as np

from .common import Answer, reachable

__all__ = ['Engine']


class Engine(abc.ABC):
    """
    One kernel family: build and query kernels.

    ``name`` is the value of the ``kernel`` argument that selects it.
    """

    name = None

    @abc.abstractmethod
    def build(self, graph, watch, threads=1):
        """
        Build the database of ``graph`` by label setting; return ``(offsets, columns, succ)``.

        ``threads`` (a positive int) is how many threads the build may use;
        an engine may use fewer (the database is the same).

        ``offsets`` (int64, H * W + 1) delimits the labels of each flat cell
        in ``columns`` (shape (1 + K, n), int32 or int64 by
        :func:`~cellmap_planner.engine.common.storage_dtype`), where they are
        sorted lexicographically; ``succ`` (uint8, n) holds their successor
        hints (:mod:`~cellmap_planner.engine.successors`).
        ``watch.check(labels)`` is called between slices of the work.
        """

    def reachable(self, graph):
        """Return, per padded cell, whether a path leads from it to the goal set."""
        return reachable(graph)

    @abc.abstractmethod
    def successors(self, offsets, columns, graph, cells=None, out=None):
        """
        Return the successor hints of the labels of flat ``cells`` (default: all).

        The one computation of the hints from the label sets
        (:mod:`~cellmap_planner.engine.successors` states the contract):
        writes them into ``out`` (uint8, n; other labels left as they are,
        a new zeroed array by default) and returns it.  Every engine gives
        the same hints.
        """

    @abc.abstractmethod
    def explore(self, offsets, columns, successors, graph, root_ids, root_cells):
        """
        Return the :class:`~cellmap_planner.engine.common.Dag` below the root labels.

        ``root_ids`` are label ids (columns), ``root_cells`` their padded
        cells; ``successors`` the hints of every label.
        """

    @abc.abstractmethod
    def count(self, dag, graph, nodes):
        """Return the exact number of paths to the goal set below each of ``nodes``."""

    @abc.abstractmethod
    def routes(self, dag, graph, nodes):
        """Return, from each of ``nodes``, the route along first edges: (L, 2) int64 cells."""

    def answer(self, offsets, columns, successors, graph, root_ids, root_cells, *,
               counts=False, route_roots=None, coverage=False):
        """
        Return the :class:`~cellmap_planner.engine.common.Answer` of a query below the roots.

        ``counts``: the path count of every root; ``route_roots``: indices
        (into the roots) of the roots to walk a route from; ``coverage``: the
        cells of the DAG.  This default explores, counts and walks with the
        other methods; engines may override it with a faster pass.
        """
        dag = self.explore(offsets, columns, successors, graph, root_ids, root_cells)
        got_counts = self.count(dag, graph, dag.root_nodes) if counts else None
        got_routes = None
        if route_roots is not None:
            got_routes = self.routes(dag, graph,
                                     dag.root_nodes[np.asarray(route_roots, dtype=np.int64)])
        cover = None
        if coverage:
            cover = np.zeros(graph.height * graph.width, dtype=bool)
            cover[graph.to_flat(dag.node_cells)] = True
            cover = cover.reshape(graph.height, graph.width)
        return Answer(got_counts, got_routes, cover)
