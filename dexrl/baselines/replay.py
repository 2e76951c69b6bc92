"""DDPG's replay memory: torchrl's TensorDictReplayBuffer with demonstrations that are never evicted.

The demonstrations fill the first slots of one LazyTensorStorage and the
writer cycles the agent's transitions over the slots after them, so one
sampler (uniform, or prioritized as in DDPGfD) draws from both. Priorities
are p = δ² + ε (+ demo_bonus for demo transitions), with ε the sampler's eps,
sampled in proportion to p^α and weighted by (p^α / p_min^α)^-β, β fixed
(Schaul et al. anneal it to 1; torchrl's PrioritizedSampler, on the torch trees
of .segment_tree).

The whole memory (stored transitions, priority trees, writer cursor, sampling
generator) goes into state_dict as plain tensors, so checkpoints load with
weights_only and a resumed run samples exactly what an uninterrupted one would.
"""

import logging
from typing import Optional

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl._extension import EXTENSION_WARNING
from torchrl.data import LazyTensorStorage, PrioritizedSampler, RandomSampler, TensorDictReplayBuffer
from torchrl.data.replay_buffers.writers import TensorDictRoundRobinWriter

from .segment_tree import MinTree, SumTree

__all__ = ["ReplayMemory", "DemoKeepingWriter", "TorchPrioritizedSampler"]


class _WithoutExtensionWarning(logging.Filter):
    """Drops torchrl's warning that its compiled trees did not load (prioritized replay "may not work")."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.getMessage() != EXTENSION_WARNING


class TorchPrioritizedSampler(PrioritizedSampler):
    """torchrl's PrioritizedSampler on torch segment trees; its state as plain tensors."""

    def __init__(self, *args, **kwargs) -> None:
        # torchrl warns when its compiled trees are missing; this sampler never uses them
        torchrl_log, quiet = logging.getLogger("torchrl"), _WithoutExtensionWarning()
        torchrl_log.addFilter(quiet)
        try:
            super().__init__(*args, **kwargs)
        finally:
            torchrl_log.removeFilter(quiet)

    def _init(self) -> None:
        self._sum_tree, self._min_tree = SumTree(self._max_capacity), MinTree(self._max_capacity)
        self._max_priority = None

    def sample(self, storage, batch_size: int) -> tuple[torch.Tensor, dict]:
        """torchrl's CPU sampling, with the point on the priority mass drawn in float64: torchrl draws it in
        float32, on points 2^-24 of the total apart, and in a large memory most low priorities lie between two."""
        self._maybe_init_from_storage(storage)
        if len(storage) == 0:
            raise RuntimeError("cannot sample from an empty replay memory")
        p_sum, p_min = self._sum_tree.query(0, len(storage)), self._min_tree.query(0, len(storage))
        mass = torch.rand(batch_size, dtype=torch.float64, generator=self._rng) * p_sum
        index = self._sum_tree.scan_lower_bound(mass).clamp_max_(len(storage) - 1)
        weight = torch.pow(self._sum_tree[index] / p_min, -self._beta)  # (p_i / p_min)^-beta
        return index, {"priority_weight": weight}

    def state_dict(self) -> dict:
        max_priority, max_index = self._max_priority
        return {"sum": self._sum_tree.state_dict(), "min": self._min_tree.state_dict(),
                "max_priority": None if max_priority is None else torch.as_tensor(max_priority),
                "max_index": None if max_index is None else torch.as_tensor(max_index)}

    def load_state_dict(self, state: dict) -> None:
        self._sum_tree.load_state_dict(state["sum"])
        self._min_tree.load_state_dict(state["min"])
        self._max_priority = None if state["max_priority"] is None else (state["max_priority"], state["max_index"])


class DemoKeepingWriter(TensorDictRoundRobinWriter):
    """Round robin over the slots after the first `protected` ones, which hold the demonstrations."""

    def __init__(self) -> None:
        super().__init__()
        self.protected = 0

    def protect(self, demos: TensorDictBase) -> torch.Tensor:
        """Write demos into the first slots, which later writes never touch."""
        if self._write_count:
            raise RuntimeError("demonstrations must be written before any other transition")
        index = torch.arange(len(demos))
        demos.set("index", index)
        self.write_at(index, demos)
        self.protected = len(demos)
        return index

    def extend(self, data: TensorDictBase) -> torch.Tensor:
        ring = self._storage.max_size - self.protected
        if len(data) > ring:
            raise ValueError(f"extend by at most the {ring} slots after the demonstrations, got {len(data)}")
        index = self.protected + (self._cursor + torch.arange(len(data))) % ring
        self._cursor = (self._cursor + len(data)) % ring
        data.set("index", index)
        return self.write_at(index, data)

    def add(self, data: TensorDictBase) -> torch.Tensor:
        return self.extend(data.unsqueeze(0))[0]

    def state_dict(self) -> dict:
        return {**super().state_dict(), "protected": self.protected}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.protected = state["protected"]


class ReplayMemory:
    """capacity agent transitions after the demos; batches of batch_size, uniform or prioritized."""

    def __init__(self, capacity: int, batch_size: int, demos: Optional[TensorDictBase] = None,
                 prioritized: bool = False, alpha: float = 0.6, beta: float = 0.4, eps: float = 1e-6,
                 demo_bonus: float = 0.0):
        size = capacity + (len(demos) if demos is not None else 0)
        self.demo_bonus = demo_bonus
        sampler = TorchPrioritizedSampler(size, alpha, beta, eps) if prioritized else RandomSampler()
        self.writer = DemoKeepingWriter()
        # its own generator, drawn from torch's: the run's seed fixes it, and it is checkpointed
        self.generator = torch.Generator().manual_seed(int(torch.randint(0, 2**62, ())))
        self.buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(size), sampler=sampler, writer=self.writer,
                                             batch_size=batch_size, generator=self.generator)
        if demos is not None:
            self.writer.protect(demos)

    def __len__(self) -> int:
        return len(self.buffer)

    @property
    def demos(self) -> int:
        return self.writer.protected

    def extend(self, transitions: TensorDictBase) -> torch.Tensor:
        """Store transitions; more than capacity at once: only the newest capacity, as round robin would keep."""
        capacity = self.buffer.storage.max_size - self.demos
        return self.buffer.extend(transitions[-capacity:] if len(transitions) > capacity else transitions)

    def sample(self) -> TensorDictBase:
        """A batch with its storage "index" and, when prioritized, its importance "priority_weight"."""
        return self.buffer.sample()

    def update_priority(self, batch: TensorDictBase, td_error: torch.Tensor) -> None:
        """p = δ² (+ the demo bonus for demo transitions); the sampler adds its eps."""
        priority = td_error.detach().reshape(-1) + self.demo_bonus * batch["is_demo"].reshape(-1).float()
        self.buffer.update_priority(batch["index"], priority)

    # -- checkpoints -----------------------------------------------------------
    def state_dict(self) -> dict:
        n = len(self.buffer)
        data = self.buffer.storage[:n].clone().to_dict() if n else None  # a copy: a view would save all capacity
        return {"size": n, "data": data,
                "sampler": self.buffer.sampler.state_dict(), "writer": self.writer.state_dict(),
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        n = state["size"]
        self.buffer.empty()  # the demos written when this memory was made are in the state too: not twice
        if n:
            data = TensorDict(state["data"], batch_size=[n])
            self.buffer.storage.set(torch.arange(n), data)
        self.buffer.sampler.load_state_dict(state["sampler"])
        self.writer.load_state_dict(state["writer"])
        self.generator.set_state(state["generator"])
