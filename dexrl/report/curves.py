"""Learning curves over seeds: at each iteration, the mean and the min–max of the seeds that logged it."""

import warnings
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .runs import Run


@dataclass
class Band:
    x: np.ndarray  # iterations, or env steps
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: int  # runs that logged the curve
    running: int  # of those, runs still in progress (no summary.json yet)
    count: np.ndarray  # at each point, the seeds that reached it (logged it, or span it in env steps)
    reaching: int  # the seeds with points on this axis: count's most

    @property
    def partial(self) -> np.ndarray:
        """The points over fewer than all the seeds: the mean of a seed that ran on is no mean of the method."""
        return (self.count > 0) & (self.count < self.reaching)

    def label(self) -> str:
        notes = [f"{self.running} running"] * bool(self.running) + ["dashed: fewer"] * bool(self.partial.any())
        return f"{self.seeds} seed{'s' if self.seeds != 1 else ''}" + (f" ({'; '.join(notes)})" if notes else "")


def band(runs: list[Run], curve: str, x: str = "iterations") -> Optional[Band]:
    """curve (e.g. "eval/success_rate") of runs against x ("iterations" or "env_steps"); None if none logged it.

    Against iterations, each point is over the seeds that logged that iteration. Seeds reach an iteration
    after different env steps where episodes end early (a dropped pen), so against env steps each seed's
    curve is interpolated onto the union of the seeds' env-step points, within its own range.
    """
    if x not in ("iterations", "env_steps"):
        raise ValueError(f"x must be iterations or env_steps, got {x!r}")
    series = []  # per run: (x, value) arrays sorted by x
    logged = running = 0
    for run in runs:
        points = run.curves.get(curve, {})
        logged += bool(points)
        running += bool(points) and not run.finished
        if x == "env_steps":
            points = {run.env_steps[i]: v for i, v in points.items() if i in run.env_steps}
        if points:
            xs = sorted(points)
            series.append((np.asarray(xs, float), np.asarray([points[i] for i in xs], float)))
    if not series:
        return None
    grid = np.unique(np.concatenate([xs for xs, _ in series]))
    stacked = np.full((len(series), len(grid)), np.nan)
    count = np.zeros(len(grid), int)
    for row, (xs, ys) in zip(stacked, series):
        inside = (grid >= xs[0]) & (grid <= xs[-1])
        if x == "iterations":  # only the iterations a seed logged
            inside &= np.isin(grid, xs)
        row[inside] = np.interp(grid[inside], xs, ys)
        count += inside
    with warnings.catch_warnings():  # a point no seed has a number for (each logged nan) stays nan: a gap
        warnings.simplefilter("ignore", RuntimeWarning)
        return Band(grid, np.nanmean(stacked, 0), np.nanmin(stacked, 0), np.nanmax(stacked, 0), logged, running,
                    count, len(series))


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
