"""A training run folder read offline: its config, summary and metrics, or why it cannot be read.

    finished     summary.json, written when the run ends
    in progress  no summary.json yet, or one from before the run was resumed for more iterations: the metrics so far
    interrupted  in progress, but no process holds its run.lock: killed, timed out or ended by Ctrl-C
                 (resume=true continues it)
    skipped      a broken summary.json, no readable config, a failed sweep job (error.txt), or a run
                 that never started (refused at start: only Hydra's files in its folder)

Runs of one task, algorithm, reward and demos that differ in a setting which
changes what they learn (say algo.step_size=0.1 and 0.2) are different
methods: `label_variants` names each by those settings.
"""

import fcntl
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

import yaml

from .._errors import first_line
from ..config import algo_run_settings, completed_algo, recorded_demos_name
from ..run_folder import CHECKPOINT_DIR, CONFIG_FILE, FAILURE_FILE, LOCK_FILE, METRICS_DIR, SUMMARY_FILE
from .scalars import read_scalars

CURVES = ("train/success_rate", "train/return", "eval/success_rate", "eval/return")
SUMMARY_NUMBERS = ("iterations", "trajectories_per_iter", "horizon")  # integers >= 0 the report needs
CONFIG_FILES = (CONFIG_FILE, ".hydra/config.yaml")
VARIANT_SECTIONS = ("task", "algo", "reward")  # a run's settings whose differences make another method
CONFIG_SECTIONS = (*VARIANT_SECTIONS, "demos")  # mappings in every config dexrl writes
IDENTITY = ("task.name", "algo.name", "reward.type")  # already in the key
DEMO_FILE = "demos.path"  # two files of one demos.name (expert demos made two ways) are two methods
DEMO_CONTENTS = "demos.sha256"  # a file made again under one path: its runs before and after are two methods


def _per_task(setting: str) -> bool:
    """A setting compared among the runs of one task: the task's own, and the demos, which are the task's."""
    return setting.startswith("task.") or setting in (DEMO_FILE, DEMO_CONTENTS)


@dataclass
class Skipped:
    path: Path
    reason: str


@dataclass
class Run:
    path: Path
    task: str
    algo: str
    reward: str
    seed: int
    demos: str  # human, expert, none
    config: dict
    summary: Optional[dict]  # None while in progress
    curves: dict[str, dict[int, float]]  # CURVES -> {iteration: value}
    env_steps: dict[int, float]  # {iteration: env steps so far}
    updated: float  # when a file of the run was last written (seconds since the epoch)
    videos: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    variant: str = ""  # "algo.step_size=0.2": how it differs from runs of the same method (label_variants)
    interrupted: bool = False  # not finished, and no process trains it

    @property
    def finished(self) -> bool:
        return self.summary is not None

    @property
    def base_key(self) -> tuple[str, str, str, str]:
        """Task, algo, reward, demos: runs sharing it are one method unless a setting tells them apart."""
        return self.task, self.algo, self.reward, self.demos

    @property
    def key(self) -> tuple[str, str, str, str, str]:
        return (*self.base_key, self.variant)

    def settings(self) -> dict[str, str]:
        """{"algo.step_size": "0.2", ...}: the settings that change what the run learns, as text."""
        top = {**self.config, "num_envs": self.config.get("num_envs") or self.config.get("trajectories_per_iter")}
        flat = {k: top[k] for k in algo_run_settings(self.config.get("algo") or {}) if top.get(k) is not None}
        for section in VARIANT_SECTIONS:
            values = self.config.get(section) or {}
            if section == "algo" and isinstance(values, dict) and values:  # added since: the run had their defaults
                values = completed_algo(values)
            for k, v in values.items():
                flat[f"{section}.{k}"] = _scale(v) if section == "task" else v
        demos = self.config.get("demos")
        if isinstance(demos, dict) and demos.get("path") and self.demos != "none":
            flat[DEMO_FILE] = demos["path"]
        contents = (self.summary or {}).get("demos_sha256")  # a finished run's (summaries since 2026-12-22)
        if isinstance(contents, str):
            flat[DEMO_CONTENTS] = contents[:12]
        return {k: v if isinstance(v, str) else json.dumps(v, default=str) for k, v in flat.items()
                if k not in IDENTITY}

    @property
    def iterations_done(self) -> int:
        steps = [max(c) for c in (*self.curves.values(), self.env_steps) if c]
        return self.summary["iterations"] if self.finished else max(steps, default=0)

    @property
    def iterations_planned(self) -> Optional[int]:
        return self.summary["iterations"] if self.finished else _planned(self.config)


def _scale(value):
    """A task's scale as the floats it means: `task.mass_scale=1` on the command line is saved as 1, the
    default as 1.0, and the two runs are one setting."""
    if isinstance(value, list):
        return [_scale(v) for v in value]
    return float(value) if isinstance(value, int) and not isinstance(value, bool) else value


def label_variants(runs: list[Run]) -> None:
    """Set each run's variant: its values of the settings that differ between runs of its method.

    Task settings and the demo file are compared among the runs of one task; the others among the
    method's runs on every task, so that a method keeps one label (one column of
    Table I) across tasks. An algo setting a run's config lacks (one written before
    the setting existed) counts at its default, what the run did; a task or reward
    setting it lacks is left out of its label."""

    settings = {id(run): run.settings() for run in runs}

    def varying(members: list[Run], task_section: bool) -> set[str]:
        values: dict[str, set[str]] = {}
        for run in members:
            for k, v in settings[id(run)].items():
                if _per_task(k) == task_section:
                    values.setdefault(k, set()).add(v)
        return {k for k, vs in values.items() if len(vs) > 1}

    per_task: dict[tuple, list[Run]] = {}
    across_tasks: dict[tuple, list[Run]] = {}
    for run in runs:
        per_task.setdefault(run.base_key, []).append(run)
        across_tasks.setdefault(run.base_key[1:], []).append(run)
    task_keys = {key: varying(members, True) for key, members in per_task.items()}
    other_keys = {key: varying(members, False) for key, members in across_tasks.items()}
    for run in runs:
        s = settings[id(run)]
        keys = sorted(task_keys[run.base_key] | other_keys[run.base_key[1:]])
        # a run without a readable config: its settings unknown, not the defaults
        run.variant = ", ".join(f"{k}={s[k]}" for k in keys if k in s) if run.config else "config unknown"


def _get(tree: dict, dotted: str):
    for part in dotted.split("."):
        if not isinstance(tree, dict) or part not in tree:
            return None
        tree = tree[part]
    return tree


def _read_summary(path: Path) -> tuple[Optional[dict], Optional[str]]:
    """(summary, None), (None, None) if there is none yet, or (None, why it is unusable)."""
    file = path / SUMMARY_FILE
    if not file.exists():
        return None, None
    try:
        summary = json.loads(file.read_text())
    except (OSError, ValueError) as e:
        return None, f"summary.json is not valid JSON ({first_line(e)})"
    if not isinstance(summary, dict):
        return None, "summary.json is not a JSON object"
    bad = [k for k in SUMMARY_NUMBERS if not _is_count(summary.get(k))]
    n = summary.get("iterations_to_90", "missing")
    if n is not None and not _is_count(n):
        bad.append("iterations_to_90")
    n_eval = summary.get("iterations_to_90_eval")  # every summary dexrl writes has it; optional here
    if n_eval is not None and not _is_count(n_eval):
        bad.append("iterations_to_90_eval")
    if bad:
        return None, (f"summary.json lacks {', '.join(bad)} (expected integers >= 0; iterations_to_90 and "
                      "iterations_to_90_eval may be null)")
    return summary, None


def _planned(config: dict) -> Optional[int]:
    """The iteration the config's run ends at (behaviour cloning alone: 0); None if it does not say."""
    return 0 if _get(config, "algo.rl") is False else _get(config, "iterations")


def _is_count(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def _read_config(path: Path) -> tuple[Optional[dict], str]:
    """The run's config (config.json, else Hydra's .hydra/config.yaml), or None; and what was wrong on the way."""
    problems = []
    for name in CONFIG_FILES:
        file = path / name
        if not file.is_file():
            problems.append(f"no {name}")
            continue
        try:
            text = file.read_text()
            config = json.loads(text) if name.endswith(".json") else yaml.safe_load(text)
        except (OSError, ValueError, yaml.YAMLError) as e:
            problems.append(f"{name} is unreadable ({first_line(e)})")
            continue
        if isinstance(config, dict):
            return config, "; ".join(problems)
        problems.append(f"{name} is not a mapping")
    broken = [p for p in problems if not p.startswith("no ")]  # what is there but unusable, else none of them
    return None, "; ".join(broken) or f"no {' or '.join(CONFIG_FILES)}"


def _run_files(path: Path) -> list[Path]:
    """What a run writes in its folder, besides Hydra's own files."""
    files = [path / CONFIG_FILE, path / SUMMARY_FILE, *path.glob("metrics/scalars/**/*.csv"),
             *path.glob(f"{CHECKPOINT_DIR}/*")]
    return [f for f in files if f.is_file()]


def _nobody_trains(path: Path) -> bool:
    """True if no process holds the run's lock, which its trainer keeps until it exits (even on SIGKILL).

    The probe takes a shared lock for an instant; a trainer starting then retries (claim_run_folder). A
    folder without run.lock (written by an older dexrl) cannot tell: False.
    """
    try:
        with open(path / LOCK_FILE) as lock:
            fcntl.flock(lock, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:  # held (BlockingIOError), missing or unreadable
        return False
    return True


def videos_in(path: Path, pattern: str = "*.mp4") -> list[Path]:
    """The video files below path (pattern "**/*.mp4": at any depth), without dangling links."""
    return sorted(p for p in path.glob(pattern) if p.is_file())


def _updated(path: Path, files: list[Path]) -> float:
    return max((f.stat().st_mtime for f in files), default=path.stat().st_mtime)


def read_run(path: Path) -> Union[Run, Skipped]:
    path = Path(path)
    summary, broken = _read_summary(path)
    if broken:
        return Skipped(path, broken)
    config, why = _read_config(path)
    not_mappings = [k for k in CONFIG_SECTIONS if config is not None and not isinstance(config.get(k, {}), dict)]
    if not_mappings:
        return Skipped(path, f"its config's {', '.join(not_mappings)} is not a mapping")
    if summary is not None and _planned(config or {}) not in (None, summary["iterations"]):
        summary = None  # resume=true with more iterations: the summary is of the run's earlier end
    failure = path / FAILURE_FILE
    if summary is None and failure.is_file():
        message = (failure.read_text(errors="replace").splitlines() or ["(no message)"])[0]
        return Skipped(path, f"failed: {message}")
    fields = {"task": "task.name", "algo": "algo.name", "reward": "reward.type", "seed": "seed"}
    identity = {k: (summary or {}).get(k, _get(config or {}, dotted)) for k, dotted in fields.items()}
    missing = [k for k, v in identity.items() if v is None]
    if missing:
        return Skipped(path, why if config is None and summary is None else
                       f"neither summary.json nor the config gives {', '.join(missing)}")
    malformed = [f"{k}={v!r}" for k, v in identity.items() if not (_is_count(v) if k == "seed" else isinstance(v, str))]
    if malformed:
        return Skipped(path, f"its {', '.join(malformed)} is not a name (seed: an integer >= 0)")
    files = _run_files(path)
    if summary is None and not files:
        return Skipped(path, "never started: no config.json, metrics or checkpoints (refused at start, or stopped "
                             "before its first checkpoint: run it again)")
    scalars = path / METRICS_DIR / "scalars"
    if config is None:
        warnings = [f"config: {why}"]
    else:  # read from .hydra/config.yaml, which Hydra writes again for every job that uses the folder
        warnings = [f"config: {why}; its settings are read from .hydra/config.yaml"] if why else []
    curves = {}
    for name in CURVES:
        curves[name], dropped = read_scalars(scalars / f"{name}.csv")
        if dropped:
            warnings.append(f"{name}.csv: {dropped} malformed line(s) ignored")
    env_steps, dropped = read_scalars(scalars / "env_steps.csv")
    if dropped:
        warnings.append(f"env_steps.csv: {dropped} malformed line(s) ignored")
    demos = recorded_demos_name(config or {})
    return Run(path=path, **identity, demos=demos, config=config or {}, summary=summary, curves=curves,
               env_steps=env_steps, updated=_updated(path, files), videos=videos_in(path, "**/*.mp4"),
               warnings=warnings, interrupted=summary is None and _nobody_trains(path))


def run_counts(runs: list[Run]) -> str:
    """"9 finished, 1 in progress, 0 interrupted"."""
    finished, interrupted = sum(r.finished for r in runs), sum(r.interrupted for r in runs)
    return f"{finished} finished, {len(runs) - finished - interrupted} in progress, {interrupted} interrupted"


def flag_repeated_seeds(runs: list[Run]) -> None:
    """Warn on each run whose method has another run of the same seed (copied or re-made run folders):
    Table I counts every run as one seed."""
    by_seed: dict[tuple, list[Run]] = {}
    for run in runs:
        by_seed.setdefault((*run.key, run.seed), []).append(run)
    for same in by_seed.values():
        if len(same) < 2:
            continue
        for run in same:
            others = ", ".join(str(r.path) for r in same if r is not run)
            run.warnings.append(f"seed {run.seed} of this method is also in {others}: Table I counts each as a seed")

