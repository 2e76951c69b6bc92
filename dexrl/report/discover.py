"""Find training runs and dexrl-eval folders under the given folders, at any depth (single runs, sweeps)."""

from pathlib import Path

import yaml

from .._errors import first_line
from .evaluations import EPISODES, Evaluation, read_evaluation
from .grid import GRID_CSV
from ..run_folder import CHECKPOINT_DIR, CONFIG_FILE, FAILURE_FILE, METRICS_DIR, SUMMARY_FILE, WANDB_DIR
from .runs import Run, Skipped, flag_repeated_seeds, label_variants, read_run

RUN_FILES = (CONFIG_FILE, SUMMARY_FILE, FAILURE_FILE)
OWN_FOLDERS = {CHECKPOINT_DIR, METRICS_DIR, WANDB_DIR}  # what a run writes inside its folder: nothing else to find


def _kind(path: Path) -> str:
    """"run", "eval", "other" (another tool's folder, e.g. dexrl-demos') or "" (none: look inside)."""
    if any((path / f).is_file() for f in RUN_FILES):
        return "run"
    if (path / EPISODES).is_file() or (path / GRID_CSV).is_file():
        return "eval"
    hydra_config = path / ".hydra" / "config.yaml"
    if not hydra_config.is_file():
        return ""
    try:
        config = yaml.safe_load(hydra_config.read_text())
    except (OSError, ValueError, yaml.YAMLError):
        return "run"  # read_run says why it is skipped
    if not isinstance(config, dict) or "algo" in config:
        return "run"
    return "eval" if "policy" in config and "noise" not in config else "other"  # noise: dexrl-demos generate


def discover(dirs: list[Path]) -> tuple[list[Run], list[Evaluation], list[Skipped]]:
    runs, evaluations, skipped, seen = [], [], [], set()
    pending = [Path(d) for d in dirs]
    while pending:
        path = pending.pop(0)
        if path.resolve() in seen or not path.is_dir():
            continue
        seen.add(path.resolve())
        kind = _kind(path)
        if kind in ("run", "eval"):
            try:
                found = read_run(path) if kind == "run" else read_evaluation(path)
            except Exception as e:  # a malformation no check above foresaw: listed, never fatal
                found = Skipped(path, f"unreadable ({type(e).__name__}: {first_line(e)})")
            {Run: runs, Evaluation: evaluations, Skipped: skipped}[type(found)].append(found)
        # a folder can hold more inside it, a run or an evaluation too (hydra.run.dir=<run>/eval)
        own = OWN_FOLDERS if kind == "run" else set()
        pending[:0] = sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith(".")
                             and p.name not in own)
    _keep_own_videos(runs, {x.path for x in (*runs, *evaluations, *skipped)})
    label_variants(runs)
    flag_repeated_seeds(runs)
    return runs, evaluations, skipped


def _keep_own_videos(runs: list[Run], found: set[Path]) -> None:
    """A run's videos, without those of a run or evaluation found inside its folder (shown with that one)."""
    for run in runs:
        run.videos = [v for v in run.videos
                      if not any(f in v.parents and run.path in f.parents for f in found)]
