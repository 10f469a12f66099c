"""
The interface both kernel families implement (numpy and numba).

An engine builds the CSR label store of a graph and answers the four steps
of a query on it: explore the DAG of optimal labels below some roots,
count its paths, walk one route per root.  Engines compute identical
results (the tests compare them); the database facade validates, stores
and delegates, and never asks which engine it holds.
"""

import abc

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
        Build the database of ``graph`` by label setting; return ``(offsets, columns)``.

        ``threads`` (a positive int) is how many threads the build may use;
        an engine may use fewer (the database is the same).

        ``offsets`` (int64, H * W + 1) delimits the labels of each flat cell
        in ``columns`` (shape (1 + K, n), int32 or int64 by
        :func:`~cellmap_planner.engine.common.storage_dtype`), where they are
        sorted lexicographically.  ``watch.check(labels)`` is called between
        slices of the work.
        """

    @abc.abstractmethod
    def explore(self, offsets, columns, graph, root_ids, root_cells):
        """
        Return the :class:`~cellmap_planner.engine.common.Dag` below the root labels.

        ``root_ids`` are label ids (columns), ``root_cells`` their padded cells.
        """

    @abc.abstractmethod
    def count(self, dag, graph, nodes):
        """Return the exact number of paths to the goal set below each of ``nodes``."""

    @abc.abstractmethod
    def routes(self, dag, graph, nodes):
        """Return, from each of ``nodes``, the route along first edges: (L, 2) int64 cells."""
