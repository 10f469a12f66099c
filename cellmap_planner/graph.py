"""
The 8-connected grid as a flat graph, padded by one obstacle cell on every side.

Kernels work on padded flat indices ``p = (row + 1) * (W + 2) + (col + 1)`` so
that a neighbour is ``p + offset[k]`` with no bounds check: the padding is
never free.  Conversions to and from the public flat index ``row * W + col``
live here and nowhere else.
"""

import numpy as np

from .conventions import motion_steps

__all__ = ['GridGraph']


class GridGraph:
    """
    Padded flat view of a validated :class:`~cellmap_planner.grid.Problem`.

    Attributes
    ----------
    height, width : int
        Size of the grid (unpadded).
    free : ndarray of bool, shape (P,)
        Free cells, padded flat.
    is_goal : ndarray of bool, shape (P,)
        Goal cells, padded flat.
    receives : ndarray of bool, shape (P,)
        Cells that may receive a label through a move: free and not a goal
        (a path ends at the first goal cell it reaches, so a goal cell keeps
        only its trivial path).
    cost : ndarray of int64, shape (K, P)
        Cost layers, padded flat (0 on the padding).
    offset, step : ndarray of int64, shape (8,)
        Flat offset and length of each move of the motion table.
    goals : ndarray of int64
        Padded flat indices of the goal cells.

    """

    def __init__(self, problem):
        h, w = problem.shape
        self.height, self.width = h, w
        self.padded_width = w + 2
        size = (h + 2) * (w + 2)
        self.size = size
        free = np.zeros((h + 2, w + 2), dtype=bool)
        free[1:-1, 1:-1] = problem.free
        self.free = free.ravel()
        cost = np.zeros((problem.costs.shape[0], h + 2, w + 2), dtype=np.int64)
        cost[:, 1:-1, 1:-1] = problem.costs
        self.cost = cost.reshape(cost.shape[0], size)
        self.goals = self.to_padded(problem.goals)
        self.is_goal = np.zeros(size, dtype=bool)
        self.is_goal[self.goals] = True
        self.receives = self.free & ~self.is_goal
        d_row, d_col, step = motion_steps(problem.straight, problem.diagonal)
        self.offset = d_row * self.padded_width + d_col
        self.step = step
        self.straight, self.diagonal = problem.straight, problem.diagonal
        self._flat_of_padded = None

    @property
    def flat_of_padded(self):
        """Return the table padded index -> public flat index (-1 on the padding), int32."""
        if self._flat_of_padded is None:
            # Written row by row in its own dtype: no temporary as large as the table.
            dtype = np.int32 if self.size < 2 ** 31 else np.int64
            table = np.full((self.height + 2, self.padded_width), -1, dtype=dtype)
            row = np.arange(self.width, dtype=dtype)
            for r in range(self.height):
                table[r + 1, 1:-1] = row + r * self.width
            self._flat_of_padded = table.ravel()
        return self._flat_of_padded

    def to_padded(self, flat):
        """Map public flat indices ``row * W + col`` to padded flat indices."""
        flat = np.asarray(flat, dtype=np.int64)
        return (flat // self.width + 1) * self.padded_width + flat % self.width + 1

    @staticmethod
    def footprint(problem):
        """
        Return the bytes the graph of ``problem`` holds, its flat index table included.

        Padded cells times: free, goal and receiving flags, the int64 cost
        layers and the int32 (int64 on huge grids) flat index.
        """
        h, w = problem.shape
        size = (h + 2) * (w + 2)
        return size * (3 + 8 * problem.costs.shape[0] + (4 if size < 2 ** 31 else 8))

    def to_flat(self, padded):
        """Map padded flat indices back to public flat indices."""
        padded = np.asarray(padded, dtype=np.int64)
        return (padded // self.padded_width - 1) * self.width + padded % self.padded_width - 1
