"""A dexrl-eval folder read offline: episodes.json, a robustness grid, videos."""

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

from .grid import GRID_CSV, GRID_PNG, read_grid
from .runs import Skipped, videos_in

EPISODES = "episodes.json"


@dataclass
class Evaluation:
    path: Path
    result: Optional[dict]  # episodes.json without its per-episode records
    grid: list[dict]  # robustness.csv's cells
    heatmap: Optional[Path]
    videos: list[Path]
    warnings: list[str] = field(default_factory=list)


def read_evaluation(path: Path) -> Union[Evaluation, Skipped]:
    path = Path(path)
    warnings, result, grid = [], None, []
    if (path / EPISODES).is_file():
        try:
            result = json.loads((path / EPISODES).read_text())
            if not isinstance(result, dict):
                raise ValueError("not a JSON object")
            rate = result.get("success_rate")
            if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 <= rate <= 1:
                raise ValueError(f"its success_rate is not a fraction: {rate!r}")
            result.pop("per_episode", None)
        except (OSError, ValueError) as e:
            result = None
            warnings.append(f"{EPISODES} is unreadable ({e})")
    if (path / GRID_CSV).is_file():
        try:
            grid = read_grid(path / GRID_CSV)
        except ValueError as e:
            warnings.append(str(e))
    heatmap = path / GRID_PNG if (path / GRID_PNG).is_file() else None
    videos = videos_in(path)
    if result is None and not grid and not videos:
        return Skipped(path, "; ".join(warnings) or f"an evaluation folder without {EPISODES}, {GRID_CSV} or videos")
    return Evaluation(path, result, grid, heatmap, videos, warnings)
