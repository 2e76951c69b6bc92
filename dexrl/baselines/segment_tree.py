"""Sum and min segment trees in torch, the part of torchrl's PrioritizedSampler that does not load here.

torchrl keeps its trees in a compiled extension (torchrl._torchrl); the 0.15
wheel's binary fails to load against torch 2.13 (undefined symbol), so
PrioritizedSampler cannot even be built. These trees have the interface the
sampler uses (leaf get/set by index tensors, query(lo, hi), scan_lower_bound)
and do each batched set or search with a few numpy ops per tree level
(numpy: its small ops cost a fraction of torch's). Nodes are float64, so sums
over a million priorities stay exact enough to sample.
"""

import math
import operator

import numpy as np
import torch

__all__ = ["SumTree", "MinTree"]


def _numpy(x, dtype) -> np.ndarray:
    """A tensor, array, list or number as a 1-d numpy array of dtype."""
    return torch.as_tensor(x).numpy().astype(dtype, copy=False).reshape(-1)


class _SegmentTree:
    """A complete binary tree over capacity leaves; subclasses give the reduction (neutral, _op, _reduce)."""

    neutral: float

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self.size = 1 << max(0, math.ceil(math.log2(max(self.capacity, 1))))
        self.nodes = np.full(2 * self.size, self.neutral)  # node i has children 2i and 2i+1; leaves from size

    def __len__(self) -> int:
        return self.capacity

    def __getitem__(self, index) -> torch.Tensor:
        """Leaf values as float32, the sampler's weight dtype."""
        index = torch.as_tensor(index)
        return torch.from_numpy(self.nodes[_numpy(index, np.int64) + self.size].astype(np.float32)).view(index.shape)

    def __setitem__(self, index, value) -> None:
        index = _numpy(index, np.int64)
        if not len(index):
            return
        value = np.broadcast_to(_numpy(value, np.float64), index.shape)
        # a repeated index keeps its last value, as sequential writes would
        reversed_first = np.unique(index[::-1], return_index=True)[1]
        keep = len(index) - 1 - reversed_first
        node = index[keep] + self.size
        self.nodes[node] = value[keep]
        while node[0] > 1:  # every node is at the same depth; repeated parents get the same value
            node = node // 2
            self.nodes[node] = self._op(self.nodes[2 * node], self.nodes[2 * node + 1])

    def query(self, lo: int, hi: int) -> float:
        """The reduction of leaves lo .. hi-1."""
        result = self.neutral
        lo, hi = int(lo) + self.size, int(hi) + self.size
        while lo < hi:
            if lo & 1:
                result = self._reduce(result, float(self.nodes[lo]))
                lo += 1
            if hi & 1:
                hi -= 1
                result = self._reduce(result, float(self.nodes[hi]))
            lo, hi = lo // 2, hi // 2
        return result

    def state_dict(self) -> dict:
        return {"capacity": self.capacity, "nodes": torch.from_numpy(self.nodes.copy())}

    def load_state_dict(self, state: dict) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(f"tree of capacity {state['capacity']} loaded into one of capacity {self.capacity}")
        self.nodes[:] = state["nodes"].numpy()


class SumTree(_SegmentTree):
    neutral = 0.0
    _op = staticmethod(np.add)  # on arrays
    _reduce = staticmethod(operator.add)  # on python floats

    def scan_lower_bound(self, mass) -> torch.Tensor:
        """For each mass m, the first leaf i whose running sum over leaves 0..i exceeds m."""
        mass = _numpy(mass, np.float64)
        node = np.ones(len(mass), dtype=np.int64)
        for _ in range(self.size.bit_length() - 1):
            left = self.nodes[2 * node]
            right = mass >= left
            mass = np.where(right, mass - left, mass)
            node = 2 * node + right
        return torch.from_numpy(node - self.size)


class MinTree(_SegmentTree):
    neutral = math.inf
    _op = staticmethod(np.minimum)
    _reduce = staticmethod(min)
