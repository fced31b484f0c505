"""A sum tree over a flat numpy array, the sampling structure of proportional PER (Schaul et al. 2015).

Layout: ``size`` is the smallest power of two >= ``capacity``; node 1 is the root, node ``i`` has children
``2i`` and ``2i + 1``, and leaf ``j`` lives at ``size + j``. Three trees share this layout: sums (for
sampling), minima (for Schaul's importance-weight normalisation) and maxima. Every operation is vectorised
over a batch; the only Python loop is over the ``log2(size)`` levels. Parents are always recomputed from
their children, so repeated updates never accumulate floating-point drift in ``total``.
"""

from __future__ import annotations

import numpy as np


class SumTree:
    """Sum/min/max tree over ``capacity`` non-negative priorities (all leaves start at 0)."""

    def __init__(self, capacity: int) -> None:
        if int(capacity) < 1:
            raise ValueError(f"SumTree capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.size = 1 << (self.capacity - 1).bit_length()  # next power of two
        self.depth = self.size.bit_length() - 1  # levels below the root
        self._sum = np.zeros(2 * self.size, dtype=np.float64)
        # Leaves never written count as +inf for min and -inf for max, so they never win.
        self._min = np.full(2 * self.size, np.inf, dtype=np.float64)
        self._max = np.full(2 * self.size, -np.inf, dtype=np.float64)

    # ----------------------------------------------------------------------------------------- queries
    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._sum[1])

    @property
    def min(self) -> float:
        """Smallest leaf written so far (+inf if none): Schaul's max importance weight uses it."""
        return float(self._min[1])

    @property
    def max(self) -> float:
        """Largest leaf written so far (-inf if none)."""
        return float(self._max[1])

    def get(self, indices: np.ndarray) -> np.ndarray:
        """Leaf values at ``indices``."""
        idx = self._check_indices(indices)
        return self._sum[idx + self.size].copy()

    @property
    def leaves(self) -> np.ndarray:
        """A copy of the ``capacity`` leaf values."""
        return self._sum[self.size : self.size + self.capacity].copy()

    # ----------------------------------------------------------------------------------------- updates
    def update(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Set leaves ``indices`` to ``priorities`` in O(batch * log n); on repeated indices the last wins."""
        idx = self._check_indices(indices)
        pr = np.asarray(priorities, dtype=np.float64).reshape(-1)
        if pr.shape != idx.shape:
            raise ValueError(f"SumTree.update: {idx.size} indices but {pr.size} priorities")
        if not np.all(np.isfinite(pr)):
            raise ValueError("SumTree.update: priorities must be finite (got NaN or inf)")
        if np.any(pr < 0):
            raise ValueError(f"SumTree.update: priorities must be >= 0 (min given {pr.min()})")
        if idx.size == 0:
            return
        # Keep the last occurrence of each index (numpy does not promise which duplicate wins).
        rev_unique, rev_first = np.unique(idx[::-1], return_index=True)
        pr = pr[::-1][rev_first]
        node = rev_unique + self.size
        self._sum[node] = pr
        self._min[node] = pr
        self._max[node] = pr
        for _ in range(self.depth):
            node = node >> 1  # stays sorted, so duplicates are neighbours
            if node.size > 1:
                node = node[np.concatenate(([True], node[1:] != node[:-1]))]
            left, right = 2 * node, 2 * node + 1
            self._sum[node] = self._sum[left] + self._sum[right]
            self._min[node] = np.minimum(self._min[left], self._min[right])
            self._max[node] = np.maximum(self._max[left], self._max[right])

    def set_all(self, priorities: np.ndarray) -> None:
        """Rebuild the whole tree from ``priorities[:capacity]`` in O(n) (used on load); unwritten = 0."""
        pr = np.asarray(priorities, dtype=np.float64).reshape(-1)
        if pr.size > self.capacity:
            raise ValueError(f"SumTree.set_all: {pr.size} priorities for capacity {self.capacity}")
        if not np.all(np.isfinite(pr)) or np.any(pr < 0):
            raise ValueError("SumTree.set_all: priorities must be finite and >= 0")
        self._sum[:] = 0.0
        self._min[:] = np.inf
        self._max[:] = -np.inf
        lo = self.size
        self._sum[lo : lo + pr.size] = pr
        self._min[lo : lo + pr.size] = pr
        self._max[lo : lo + pr.size] = pr
        while lo > 1:
            hi, lo = lo, lo // 2
            self._sum[lo:hi] = self._sum[2 * lo : 2 * hi : 2] + self._sum[2 * lo + 1 : 2 * hi : 2]
            self._min[lo:hi] = np.minimum(self._min[2 * lo : 2 * hi : 2], self._min[2 * lo + 1 : 2 * hi : 2])
            self._max[lo:hi] = np.maximum(self._max[2 * lo : 2 * hi : 2], self._max[2 * lo + 1 : 2 * hi : 2])

    # ---------------------------------------------------------------------------------------- sampling
    def find_prefix_sum(self, values: np.ndarray) -> np.ndarray:
        """For each v in ``values`` (in [0, total)), the leaf i with prefix(i) <= v < prefix(i + 1).

        Vectorised descent, one step per level. A branch whose sum is 0 is never taken, so a zero-priority
        leaf is never returned even when rounding pushes ``v`` to ``total`` or past it.
        """
        v = np.asarray(values, dtype=np.float64).reshape(-1).copy()
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ValueError("SumTree.find_prefix_sum: values must be finite and >= 0")
        if self._sum[1] <= 0.0:
            raise ValueError("SumTree.find_prefix_sum: the tree is empty (total priority is 0)")
        node = np.ones(v.shape, dtype=np.int64)
        for _ in range(self.depth):
            left = 2 * node
            left_sum = self._sum[left]
            go_right = (v >= left_sum) & (self._sum[left + 1] > 0.0)
            v = np.where(go_right, v - left_sum, v)
            node = left + go_right
        return node - self.size

    # --------------------------------------------------------------------------------------- internals
    def _check_indices(self, indices: np.ndarray) -> np.ndarray:
        idx = np.asarray(indices).reshape(-1)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"SumTree: indices must be integers, got dtype {idx.dtype}")
        idx = idx.astype(np.int64, copy=False)
        if idx.size and (idx.min() < 0 or idx.max() >= self.capacity):
            raise ValueError(
                f"SumTree: indices must lie in [0, {self.capacity}), got [{idx.min()}, {idx.max()}]"
            )
        return idx
