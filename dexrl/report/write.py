"""The whole report from run folders: Table I (Markdown, CSV), learning curves (PNG), report.html."""

from dataclasses import dataclass
from pathlib import Path

from ..run_folder import CONFIG_FILE
from .discover import discover
from .evaluations import EPISODES, Evaluation
from .figures import METRICS, learning_curves
from .grid import GRID_CSV
from .html import page
from .runs import Run, Skipped
from .table import table_rows, to_csv, to_markdown

TABLE_MD, TABLE_CSV, HTML = "table1.md", "table1.csv", "report.html"


@dataclass
class Report:
    runs: list[Run]
    evaluations: list[Evaluation]
    skipped: list[Skipped]
    files: list[Path]  # everything written, report.html last


def write_report(dirs: list[Path], out: Path) -> Report:
    """Read every run folder and dexrl-eval folder under dirs; write the report into out."""
    dirs, out = [Path(d) for d in dirs], Path(out)
    runs, evaluations, skipped = discover(dirs)
    if not (runs or evaluations or skipped):  # a mistyped folder: an empty report would look like success
        raise ValueError(f"no run folders (with {CONFIG_FILE}) or dexrl-eval folders (with {EPISODES} or "
                         f"{GRID_CSV}) in {', '.join(map(str, dirs))}")
    out.mkdir(parents=True, exist_ok=True)
    rows = table_rows(runs)
    (out / TABLE_MD).write_text(to_markdown(rows))
    (out / TABLE_CSV).write_text(to_csv(rows))
    figures = {}
    for metric, label in METRICS.items():
        for x, x_label in (("iterations", "iterations"), ("env_steps", "env steps")):
            file = out / f"{metric}_vs_{x}.png"
            if learning_curves(runs, metric, x, file) is not None:
                figures[f"{label} against {x_label}"] = file
            else:  # no curve to draw: an earlier report's figure in out would pass for this report's
                file.unlink(missing_ok=True)
    html = page(dirs, rows, runs, evaluations, skipped, figures, [TABLE_MD, TABLE_CSV])
    (out / HTML).write_text(html)
    files = [out / TABLE_MD, out / TABLE_CSV, *figures.values(), out / HTML]
    return Report(runs, evaluations, skipped, files)
