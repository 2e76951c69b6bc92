"""A robustness grid's files: robustness.csv (one row per mass x size cell) and its heatmap
robustness.png. dexrl-eval writes them; the report reads them."""

import csv
import io
from pathlib import Path

from .._atomic import write_text_atomically
from .figures import heatmap

GRID_CSV = "robustness.csv"
GRID_PNG = "robustness.png"
COLUMNS = ("mass_scale", "size_scale", "success_rate", "mean_return", "episodes")
EVALUATED = ("task", "policy", "policy_file", "reward", "seed", "actions")  # the same in every row: what was scored


def write_grid(cells: list[dict], out_dir: Path, title: str, evaluated: dict) -> tuple[Path, Path]:
    """robustness.csv and robustness.png in out_dir from cells with the COLUMNS keys; each row also names what
    was evaluated (the EVALUATED keys), so that the CSV says what it holds once copied out of its run folder."""
    out_dir.mkdir(parents=True, exist_ok=True)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, COLUMNS + EVALUATED, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows({**cell, **evaluated} for cell in cells)
    write_text_atomically(out_dir / GRID_CSV, buffer.getvalue())
    return out_dir / GRID_CSV, heatmap(cells, out_dir / GRID_PNG, title)


def read_grid(path: Path) -> list[dict]:
    """The cells of a robustness.csv; ValueError naming the file if it is not one."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        return [{k: (int if k == "episodes" else float)(row[k]) for k in COLUMNS} for row in rows]
    except (OSError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path} is not a robustness grid with columns {', '.join(COLUMNS)} ({e})") from None
