"""The four tasks of the paper, by name."""

from .base import Outcome, SimArrays, Task
from .door import Door
from .hammer import Hammer
from .pen import Pen
from .relocate import Relocate

TASKS: dict[str, type[Task]] = {t.name: t for t in (Relocate, Pen, Door, Hammer)}

__all__ = ["TASKS", "Task", "SimArrays", "Outcome"]
