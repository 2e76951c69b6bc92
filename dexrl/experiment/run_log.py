"""Metrics of a run: CSV (torchrl's CSVLogger) and an offline W&B run, both flushed as they go, the CSVs
also on disk (fsync) before each checkpoint.

On resume, CSV rows written after the checkpoint being resumed are dropped, so
the files read as if the run had never stopped. The W&B run continues under its
id; W&B's history cannot be cut, so the iterations redone after the checkpoint
are logged to it again (the same numbers, a resume being exact, but for
timings), and W&B drops rows logged for a step below its current one. On a fresh start,
an earlier attempt that was cut off before its first checkpoint leaves nothing
behind: its CSV rows and its W&B run are removed, since its work is redone.
"""

import os
import shutil
import warnings
from pathlib import Path
from typing import Optional

from torchrl.record.loggers.csv import CSVLogger

from ..run_folder import METRICS_DIR, WANDB_DIR, scalar_lines
from .._atomic import write_atomically


class RunLog:
    """resumed_at: the iteration of the checkpoint a resume continues from (None: a fresh start)."""

    def __init__(self, run_dir: Path, use_wandb: bool, config: dict, wandb_id: Optional[str] = None,
                 resumed_at: Optional[int] = None):
        self.run_dir = run_dir
        self.csv = CSVLogger(exp_name=METRICS_DIR, log_dir=str(run_dir))
        if resumed_at is None:
            self._discard_attempt()
        else:
            self._truncate_after(resumed_at)
        self.wandb = None
        self.wandb_id = wandb_id
        if use_wandb:
            self.wandb = self._wandb(config, wandb_id)

    def _wandb(self, config: dict, wandb_id: Optional[str]):
        os.environ.setdefault("WANDB_MODE", "offline")
        os.environ.setdefault("WANDB_SILENT", "true")
        from torchrl.record.loggers.wandb import WandbLogger

        logger = WandbLogger(exp_name=self.run_dir.name, offline=True, save_dir=str(self.run_dir),
                             id=wandb_id, project="dexrl", config=config, resume="allow",
                             log_env_packages=False)
        self.wandb_id = logger.experiment.id
        return logger

    @property
    def scalars_dir(self) -> Path:
        return Path(self.csv.experiment.log_dir) / "scalars"

    def log(self, metrics: dict, step: int) -> None:
        for name, value in metrics.items():
            self.csv.log_scalar(name, float(value), step=step)
        if self.wandb is not None:
            self.wandb.experiment.log({k: float(v) for k, v in metrics.items()}, step=step)

    def sync(self) -> None:
        """The CSV rows so far on disk, not only flushed to the OS: before a checkpoint that a resume after a
        power cut would continue from, so that none of the rows it counts as written is lost."""
        for fd in self.csv.experiment.files.values():
            fd.flush()
            os.fsync(fd.fileno())

    def _discard_attempt(self) -> None:
        """Remove the CSV files and W&B runs an attempt left without a checkpoint: its work is redone from the
        start, and W&B would otherwise hold it as a second run."""
        for path in self.scalars_dir.rglob("*.csv"):
            path.unlink()
        for path in (self.run_dir / WANDB_DIR).glob("offline-run-*"):
            shutil.rmtree(path)

    def _truncate_after(self, step: int) -> None:
        """Drop CSV rows logged after `step` (work lost with a crash, redone on resume), and lines a crash
        damaged (a warning names the file)."""
        for path in self.scalars_dir.rglob("*.csv"):
            lines = scalar_lines(path.read_text(errors="replace"))
            damaged = sum(p is None for _, p in lines)
            if damaged:
                warnings.warn(f"{path}: dropped {damaged} damaged line(s) on resume", stacklevel=2)
            kept = "".join(f"{line}\n" for line, p in lines if p is not None and p[0] <= step)
            # atomically, so a crash here loses no checkpointed row
            write_atomically(path, lambda f: f.write(kept), mode="w")

    def close(self, failed: bool = False, preempted: bool = False) -> None:
        """preempted: stopped by a signal, to be resumed; W&B shows such a run as preempted."""
        for fd in self.csv.experiment.files.values():
            fd.close()
        if self.wandb is not None:
            if preempted:
                self.wandb.experiment.mark_preempting()
            self.wandb.experiment.finish(exit_code=1 if failed or preempted else 0)
