"""Learning curves over seeds: at each iteration, the mean and the min–max of the seeds that logged it."""

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .runs import Run


@dataclass
class Band:
    x: np.ndarray  # iterations, or the seeds' mean env steps at those iterations
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: int  # runs that logged the curve
    running: int  # of those, runs still in progress (no summary.json yet)

    def label(self) -> str:
        running = f" ({self.running} running)" if self.running else ""
        return f"{self.seeds} seed{'s' if self.seeds != 1 else ''}{running}"


def band(runs: list[Run], curve: str, x: str = "iterations") -> Optional[Band]:
    """curve (e.g. "eval/success_rate") of runs against x ("iterations" or "env_steps"); None if none logged it."""
    if x not in ("iterations", "env_steps"):
        raise ValueError(f"x must be iterations or env_steps, got {x!r}")
    values: dict[int, list[float]] = {}
    steps: dict[int, list[float]] = {}
    logged = running = 0
    for run in runs:
        points = run.curves.get(curve, {})
        logged += bool(points)
        running += bool(points) and not run.finished
        for iteration, value in points.items():
            if x == "env_steps" and iteration not in run.env_steps:
                continue
            values.setdefault(iteration, []).append(value)
            steps.setdefault(iteration, []).append(run.env_steps.get(iteration, np.nan))
    if not values:
        return None
    its = sorted(values)
    xs = its if x == "iterations" else [float(np.mean(steps[i])) for i in its]
    return Band(np.asarray(xs, float), np.array([np.mean(values[i]) for i in its]),
                np.array([min(values[i]) for i in its]), np.array([max(values[i]) for i in its]), logged, running)


def bands_by_task(runs: list[Run], curve: str, x: str) -> dict[str, dict[tuple, Band]]:
    """{task: {(algo, reward, demos, variant): Band}} for the runs that logged curve (not by label: labels may
    coincide)."""
    groups: dict[tuple, list[Run]] = {}
    for run in runs:
        groups.setdefault(run.key, []).append(run)
    out: dict[str, dict[tuple, Band]] = {}
    for (task, *method), members in sorted(groups.items()):
        b = band(members, curve, x)
        if b is not None:
            out.setdefault(task, {})[tuple(method)] = b
    return out
