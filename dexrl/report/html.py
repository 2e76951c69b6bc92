"""report.html: one self-contained page (images and videos inlined as base64, no scripts, no network)."""

import base64
import json
import time
from html import escape
from pathlib import Path

from .._errors import first_line
from .evaluations import Evaluation
from .runs import Run, Skipped, run_counts
from .table import HOURS, Row, fmt, median, method_label, n_cell, run_n

MAX_INLINE_VIDEO_BYTES = 20_000_000  # larger videos are linked, not inlined
STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
img, video { max-width: 100%; }
pre { background: #f7f7f7; padding: 0.5em; max-height: 30em; overflow: auto; }
.in-progress { color: #a60; font-weight: bold; }
.finished { color: #070; }
.warning { color: #a00; }
"""


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode()}"


def _image(path: Path, alt: str) -> str:
    return f'<img src="{_data_uri(path, "image/png")}" alt="{escape(alt)}">'


def _video(path: Path) -> str:
    try:
        if path.stat().st_size > MAX_INLINE_VIDEO_BYTES:
            return f'<p><a href="{escape(path.resolve().as_uri())}">{escape(path.name)}</a> (too large to inline)</p>'
        source = _data_uri(path, "video/mp4")
    except OSError as e:  # removed or unreadable since the folder was read
        return f'<div class="warning">{escape(path.name)} is unreadable ({escape(first_line(e))})</div>'
    return (f'<figure><video controls loop muted src="{source}"></video>'
            f"<figcaption>{escape(path.name)}</figcaption></figure>")


def _table(header: list[str], rows: list[list[str]]) -> str:
    """A table of already escaped cells."""
    head = "".join(f"<th>{h}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _number(x, pattern: str, scale: float = 1.0) -> str:
    """x formatted, or – if it is not a number (a summary may hold anything)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return "–"
    return escape(pattern.format(x * scale if scale != 1.0 else x))


def _when(seconds: float) -> str:
    return time.strftime("%Y-%m-%d %H:%M", time.localtime(seconds))


def _table_one(rows: list[Row]) -> str:
    cells = [[escape(r.task), escape(r.method), str(len(r.seeds)), escape(n_cell(r)), escape(fmt(median(r.hours), 2)),
              escape(fmt(median(r.n_eval))), str(r.in_progress), escape(fmt(r.paper_n))] for r in rows]
    return _table(["Task", "Method", "Seeds", "N median (min–max)", "Robot hours", "N (mean policy)", "In progress",
                   "Paper N"], cells)


def _run_row(run: Run) -> list[str]:
    s = run.summary or {}
    status = ('<span class="finished">finished</span>' if run.finished else
              f'<span class="in-progress">{"interrupted" if run.interrupted else "in progress"}</span> '
              f'(last written {_when(run.updated)}{"; resume=true continues it" if run.interrupted else ""})')
    planned = run.iterations_planned
    n = fmt(run_n(s)) if run.finished else "–"
    config = escape(json.dumps(run.config, indent=1, default=str)) if run.config else "(no readable config)"
    notes = "".join(f'<div class="warning">{escape(w)}</div>' for w in run.warnings)
    videos = "".join(_video(v) for v in run.videos)
    versions = s.get("versions")  # another mujoco release simulates differently: show what made the run
    if isinstance(versions, dict):
        notes += f'<div>{escape(", ".join(f"{k} {v}" for k, v in versions.items()))}</div>'
    label = method_label(run.algo, run.reward, run.demos, run.variant)
    return [escape(label), escape(run.task), escape(str(run.seed)), status,
            f"{run.iterations_done} / {planned if planned is not None else '?'}", escape(n),
            _number(s.get("final_success_rate"), "{:.2f}"), _number(s.get("env_steps"), "{:,}"),
            _number(s.get("wall_time_s"), "{:.2f}", scale=1 / 3600),
            f"<code>{escape(str(run.path))}</code>{notes}"
            f"<details><summary>config</summary><pre>{config}</pre></details>{videos}"]


def _evaluation(ev: Evaluation) -> str:
    parts = [f"<h3><code>{escape(str(ev.path))}</code></h3>"]
    if ev.result:
        keys = ("task", "policy", "episodes", "stochastic", "mass_scale", "size_scale", "success_rate", "reward",
                "mean_return")
        parts.append(_table(list(keys), [[escape(str(ev.result.get(k, "–"))) for k in keys]]))
    if ev.heatmap is not None:
        parts.append(_image(ev.heatmap, "robustness heatmap"))
    if ev.grid:
        keys = list(ev.grid[0])
        parts.append(_table(keys, [[escape(f"{c[k]:g}") for k in keys] for c in ev.grid]))
    parts += [_video(v) for v in ev.videos]
    parts += [f'<div class="warning">{escape(w)}</div>' for w in ev.warnings]
    return "\n".join(parts)


def page(dirs: list[Path], rows: list[Row], runs: list[Run], evaluations: list[Evaluation], skipped: list[Skipped],
         figures: dict[str, Path], table_files: list[str]) -> str:
    out = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>dexrl report</title><style>{STYLE}</style>"
           "</head><body><h1>dexrl report</h1>",
           f"<p>{len(runs)} runs ({run_counts(runs)}), {len(skipped)} skipped, "
           f"{len(evaluations)} evaluations; from {escape(', '.join(map(str, dirs)))}; written {_when(time.time())}.</p>",
           "<h2>Table I: iterations N to 90 % success</h2>",
           "<p>N: the first iteration whose sampled trajectories succeed at least 90 % of the time, median over the "
           f"finished seeds (min–max); ∞: never. Robot hours: {escape(HOURS)}. In progress: runs without "
           "their summary yet, interrupted ones included. Also as "
           + ", ".join(f'<a href="{escape(f)}">{escape(f)}</a>' for f in table_files) + ".</p>",
           _table_one(rows) if rows else "<p>No runs found.</p>"]
    if figures:
        out.append("<h2>Learning curves</h2><p>Mean over seeds, min–max shaded.</p>")
        out += [f"<h3>{escape(title)}</h3>{_image(path, title)}" for title, path in figures.items()]
    if runs:
        out.append("<h2>Runs</h2>")
        header = ["Method", "Task", "Seed", "Status", "Iterations", "N", "Final success", "Env steps", "Wall hours",
                  "Folder"]
        ordered = sorted(runs, key=lambda r: (r.key, r.seed))
        out.append(_table(header, [_run_row(r) for r in ordered]))
    if evaluations:
        out.append("<h2>Evaluations</h2>")
        out += [_evaluation(ev) for ev in evaluations]
    if skipped:
        out.append("<h2>Skipped</h2>")
        out.append(_table(["Folder", "Reason"], [[f"<code>{escape(str(s.path))}</code>", escape(s.reason)]
                                                 for s in skipped]))
    out.append("</body></html>")
    return "\n".join(out) + "\n"
