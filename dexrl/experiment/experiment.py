"""One training run: setup in a fixed order, then the iteration loop.

    seed -> demos (checked against the task) -> envs -> agent -> sampler -> checkpoint (resume?) -> log
    per iteration: sample `trajectories_per_iter` whole episodes, update, evaluate every
    `eval.every` iterations, log, checkpoint; at the end summary.json. Told to stop (SIGTERM, SIGUSR1/2), a
    run checkpoints the iteration it is in when that ends, then stops (stop.py).

Iteration k (1-based) is the k-th RL iteration; its train/success_rate is that
of its own sampled, stochastic episodes, drawn before its update (the paper's
measure). Iteration 0 is the policy after BC pretraining. The experiment never
sees Hydra: it takes an ExperimentConfig and a run folder.

resume=true continues from the latest checkpoint, starts afresh in a folder
without one, and returns the saved summary, doing nothing, of a run that already
ended at the requested iteration (and was not resumed for another length since):
a re-run sweep skips finished runs. A run resumed with a larger `iterations`
continues exactly as a run asked for the full length at once; it keeps the
evaluation its shorter run ended with (off the `eval.every` schedule, that one
draws from copies of the generators).
A smaller `iterations` than the run has reached is refused.
"""

import fcntl
import importlib.metadata
import json
import logging
import os
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import IO, Optional

import torch
from tqdm import tqdm

from .._errors import first_line
from ..algorithms import algorithm_checks, build_agent
from ..collectors import EpisodeSampler, EpisodeStats, episode_stats
from ..demos import HDF5_SUFFIXES, check_replayable, demos_fingerprint, expert_demos_file, load_demos
from ..demos.minari import is_dataset_id
from ..envs import REWARDS, TASKS, make_env
from ..config import (DemosConfig, ExperimentConfig, completed_algo, one_of, refuse_bad_values, saved_demos_name,
                      seed_check, thread_checks)
from ..evaluation import eval_num_envs, evaluate
from ..run_folder import (CHECKPOINT_DIR, CONFIG_FILE, FAILURE_FILE, LOCK_FILE, METRICS_DIR, POLICY_FILE,
                          SUMMARY_FILE, RunRefused, checkpoint_iteration, latest_checkpoint, note_claimed)
from .._atomic import remove_cut_off_writes, write_atomically, write_text_atomically
from .checkpoint import load_checkpoint, save_checkpoint, unusable_checkpoint_fix
from .run_log import RunLog
from .stop import StopOnSignal

LOGGER = logging.getLogger(__name__)
SUCCESS_GOAL = 0.9
LOCK_ATTEMPTS = 5  # tries, 0.1 s apart, to lock a run folder before refusing it
# threads: MuJoCo's results do not depend on it, and the update keeps the torch threads the run started with
RESUMABLE_CHANGES = frozenset({"resume", "iterations", "progress", "threads"})
# where the demos are may change too, if their contents do not: a checkpoint records their SHA-256
MOVABLE = frozenset({"demos.path"})
# what _restore reads without a default (older checkpoints lack update_threads and demos_sha256)
CHECKPOINT_KEYS = ("iteration", "env_steps", "wall_time", "history", "started", "agent", "torch_rng", "env_rng",
                   "eval_env_rng", "wandb_id")
NUMERIC_PACKAGES = ("mujoco", "torch", "torchrl", "tensordict", "numpy")  # what a run's numbers depend on


def first_iteration_reaching(history: list[dict], key: str, goal: float = SUCCESS_GOAL) -> Optional[int]:
    """The first iteration >= 1 whose `key` is at least goal, or None.

    Within 1e-6 of the goal counts: histories logged before success rates were
    exact fractions hold float32 values such as 0.89999998 for 180 of 200.
    """
    for row in history:
        if row["iteration"] >= 1 and key in row and row[key] >= goal - 1e-6:
            return row["iteration"]
    return None


def on_schedule(iteration: int, every: int) -> bool:
    """Whether a task done every `every` iterations (evaluations, checkpoints; 0: never) falls on this one."""
    return every > 0 and iteration % every == 0


def planned_iterations(cfg: ExperimentConfig) -> int:
    """The iteration a run of cfg ends at (behaviour cloning alone: 0)."""
    return cfg.iterations if cfg.algo.rl else 0


def validate(cfg: ExperimentConfig) -> None:
    """Refuse bad values before any work starts, naming the key and what was expected."""
    cfg.task.check()
    checks = [
        one_of("reward.type", cfg.reward.type, REWARDS),
        seed_check(cfg.seed),
        (cfg.iterations >= 0, "iterations", ">= 0", cfg.iterations),
        (cfg.trajectories_per_iter >= 1, "trajectories_per_iter", ">= 1", cfg.trajectories_per_iter),
        (0 <= cfg.num_envs <= cfg.trajectories_per_iter, "num_envs",
         ">= 0 (0: trajectories_per_iter) and at most trajectories_per_iter (more would simulate episodes that "
         "are thrown away)", cfg.num_envs),
        (cfg.eval.every >= 0, "eval.every", ">= 0", cfg.eval.every),
        (cfg.eval.episodes >= 1, "eval.episodes", ">= 1", cfg.eval.episodes),
        (cfg.checkpoint_every >= 1, "checkpoint_every", ">= 1", cfg.checkpoint_every),
        *thread_checks(cfg),
        (cfg.demos.source in ("file", "none"), "demos.source", "file or none", cfg.demos.source),
    ]
    checks += algorithm_checks(cfg.algo, TASKS[cfg.task.name])  # each algorithm family checks its own values
    refuse_bad_values(checks)
    if cfg.algo.reads_demos() and (cfg.demos.source == "none" or not cfg.demos.path):
        raise ValueError(f"algo {cfg.algo.name} needs demonstrations: set demos (e.g. demos=human) or demos.path")


def _changed_keys(saved: dict, now: dict, prefix: str = "") -> list[str]:
    """The dotted keys whose values differ between two nested configs, sorted."""
    changed = []
    for k in sorted(set(saved) | set(now)):
        a, b = saved.get(k), now.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            changed += _changed_keys(a, b, f"{prefix}{k}.")
        elif a != b:
            changed.append(f"{prefix}{k}")
    return changed


def claim_run_folder(run_dir: Path) -> IO:
    """Lock run_dir/run.lock for this run; refuse a folder that another running process holds.

    Two jobs of one sweep whose configs map to the same folder would otherwise both write
    there. The lock is the OS's (flock): it ends with the process, even on SIGKILL, so a
    crashed run's folder is free for resume=true.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = open(run_dir / LOCK_FILE, "w")
    for _ in range(LOCK_ATTEMPTS):  # dexrl-report probes the lock for an instant: retry past that
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            note_claimed(run_dir)
            return lock
        except BlockingIOError:
            time.sleep(0.1)
    lock.close()
    raise RunRefused(f"run folder {run_dir} is in use by another running dexrl process: wait for it, or "
                     "choose another run folder (hydra.run.dir=...; in a sweep whose jobs share a folder, "
                     "hydra.sweep.subdir=...)")


def package_versions() -> dict[str, str]:
    """The versions installed here; a run records those that did its latest work (summary.json's versions):
    another mujoco release simulates the tasks differently."""
    return {name: importlib.metadata.version(name) for name in NUMERIC_PACKAGES}


def missing_demos_hint(task: str, path: str) -> str:
    """Where else demonstrations for `task` can come from: an expert's, or Minari's human ones."""
    if Path(path).suffix.lower() in HDF5_SUFFIXES:
        hint = f"make it from an expert with `dexrl-demos generate task={task} policy=<expert> out={path}`"
    else:
        expert_demos = Path(os.environ.get("DEXRL_DATA_DIR", "data")) / expert_demos_file(task)  # demos=expert's
        hint = (f"make some from an expert with `dexrl-demos generate task={task} policy=<expert> "
                f"out={expert_demos}`, then demos=expert")
    if not is_dataset_id(path):
        hint += f"; or read the human ones from Minari with demos=minari (D4RL/{task}/human-v2)"
    return hint


class Experiment:
    def __init__(self, cfg: ExperimentConfig, run_dir: Path):
        validate(cfg)
        if not cfg.algo.reads_demos():  # the demos group's default is irrelevant: record that there were none
            cfg = replace(cfg, demos=DemosConfig(name="none", source="none"))
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self._moved: list[str] = []  # settings that may change on resume if what they point at does not
        self.checkpoint_dir = self.run_dir / CHECKPOINT_DIR
        resume_from = latest_checkpoint(self.checkpoint_dir)
        if resume_from is not None and not cfg.resume:
            raise RunRefused(f"run folder {self.run_dir} already holds checkpoints: pass resume=true to continue "
                             "it, or choose another run folder")
        if resume_from is not None:  # before any work: a changed config or a shorter run is refused at once
            self._check_same_run()
            reached = checkpoint_iteration(resume_from)
            if reached > planned_iterations(cfg):
                raise RunRefused(f"resume=true with iterations={cfg.iterations}, but the run in {self.run_dir} is "
                                 f"at iteration {reached} already: ask for iterations >= {reached}")
        self.finished = self._finished_summary() if cfg.resume else None
        if self.finished is not None:
            return  # nothing left to do: run() returns the saved summary
        if resume_from is None and (self.run_dir / SUMMARY_FILE).exists():  # its checkpoints deleted, to save space
            moved = f" (its demos are found at {cfg.demos.path} now: give the run's own path)" if self._moved else ""
            raise RunRefused(f"run folder {self.run_dir} holds a finished run (its {SUMMARY_FILE}) and no checkpoint "
                             f"to continue it from{moved}: choose another run folder, or remove this one to run it "
                             "again")
        if cfg.resume and resume_from is None and (self.run_dir / CONFIG_FILE).exists():  # cut off before its
            LOGGER.info("resume=true, but %s holds no checkpoint: starting the run again", self.run_dir)  # first
        self._lock = claim_run_folder(self.run_dir)
        if resume_from is None:  # a run in progress from here on (dexrl-report), until its setup fails
            self._write_config()
        self.log: Optional[RunLog] = None  # set up last in _build: only a resume's config write follows it
        try:
            self._build(resume_from)
        except BaseException:
            if resume_from is None:
                (self.run_dir / CONFIG_FILE).unlink(missing_ok=True)
            if self.log is not None:
                self.log.close(failed=True)
            self._lock.close()
            raise
        self._take_over()

    def _take_over(self) -> None:
        """Set up, the run trains in its folder: the leftovers of an attempt that failed (its error.txt) or that
        a crash cut off mid-write (temporary files) go; a resume refused while setting up left them as they were."""
        (self.run_dir / FAILURE_FILE).unlink(missing_ok=True)
        metrics = self.run_dir / METRICS_DIR
        remove_cut_off_writes([self.run_dir, self.checkpoint_dir, *(p for p in metrics.rglob("*") if p.is_dir())])

    def _build(self, resume_from: Optional[Path]) -> None:
        cfg = self.cfg
        torch.set_num_threads(cfg.torch_threads)
        # the update's torch threads: the cores this process may use; a resumed run keeps its first
        # count, since torch's float sums (and so the run's numbers) depend on it
        self.update_threads = cfg.threads or len(os.sched_getaffinity(0))
        # the value net's weight decay drives weights into denormals, which make CPU matmuls ~100x slower
        torch.set_flush_denormal(True)
        torch.manual_seed(cfg.seed)
        self.demos = self._load_demos()
        self.demos_sha256 = None if self.demos is None else demos_fingerprint(self.demos)
        task = cfg.task
        num_envs = cfg.num_envs or cfg.trajectories_per_iter
        options = dict(threads=cfg.threads, mass_scale=task.mass_scale, size_scale=task.size_scale)
        self.env = make_env(task.name, num_envs, cfg.reward.type, seed=cfg.seed, **options)
        self.eval_env = make_env(task.name, eval_num_envs(cfg.eval.episodes), cfg.reward.type,
                                 seed=cfg.seed + 1_000_003, **options)
        self.agent = build_agent(cfg.algo, self.env, self.demos)
        self.sampler = EpisodeSampler(self.env, self.agent.actor, cfg.trajectories_per_iter)
        self.iteration, self.env_steps, self.wall_time, self.history = 0, 0, 0.0, []
        self._learning_time = 0.0  # of the current iteration, spent learning (not sampling)
        self.started = False  # BC pretraining done
        self.versions: Optional[dict] = None  # the packages' that did the run's latest work (package_versions)
        self._released = False  # logs, sampler and folder lock let go of (_release)
        wandb_id = None
        if resume_from is not None:
            wandb_id = self._restore(resume_from, load_checkpoint(resume_from, required=CHECKPOINT_KEYS))
            LOGGER.info("resuming from %s: iteration %d done, %d env steps", resume_from, self.iteration,
                        self.env_steps)
        self.log = RunLog(self.run_dir, cfg.wandb, asdict(cfg), wandb_id,
                          resumed_at=None if resume_from is None else self.iteration)
        if resume_from is not None:  # a fresh run wrote its config.json when it claimed the folder
            self._write_config()

    def _write_config(self) -> None:
        write_text_atomically(self.run_dir / CONFIG_FILE, json.dumps(asdict(self.cfg), indent=1))

    def _check_same_run(self) -> dict:
        """A resumed run must be the same run: only RESUMABLE_CHANGES (its length, threads, display) may change.
        Returns the folder's config.json as saved (its iterations as written)."""
        config_file = self.run_dir / CONFIG_FILE
        try:
            saved = json.loads(config_file.read_text())
        except (OSError, ValueError) as e:
            raise RunRefused(f"resume=true in {self.run_dir}, but its config {config_file} cannot be read "
                             f"({first_line(e)}): the run's own record of its "
                             "settings is needed to continue it (its .hydra/config.yaml is this command's, which "
                             "Hydra wrote just now); or start the run in another folder") from None
        if not isinstance(saved, dict):
            raise RunRefused(f"resume=true in {self.run_dir}, but its config {config_file} is not a JSON object")
        now = json.loads(json.dumps(asdict(self.cfg)))
        if isinstance(saved.get("algo"), dict):  # settings added since: the run had their defaults
            saved["algo"] = json.loads(json.dumps(completed_algo(saved["algo"])))
        if not self.cfg.algo.reads_demos():  # saved before runs without demos recorded none
            saved["demos"] = now["demos"]
        elif isinstance(saved.get("demos"), dict):  # saved before demos.name existed
            saved["demos"]["name"] = saved_demos_name(saved["demos"])
        differs = _changed_keys(saved, now)
        changed = [k for k in differs if k not in RESUMABLE_CHANGES | MOVABLE]
        self._moved = [k for k in differs if k in MOVABLE]
        if changed:
            raise RunRefused(f"resume=true in {self.run_dir}, but the config differs from the saved one in: "
                             f"{', '.join(changed)} (only {', '.join(sorted(RESUMABLE_CHANGES))} may change, and "
                             "demos.path to the same demos; in a sweep, jobs that differ only there share a folder: "
                             "give them hydra.sweep.subdir=...)")
        return saved

    def _finished_summary(self) -> Optional[dict]:
        """The saved summary if this run already ended at the requested iteration, else None (also if its demos
        moved: the run then resumes at its end, which checks their contents and does nothing else)."""
        try:
            summary = json.loads((self.run_dir / SUMMARY_FILE).read_text())
        except (OSError, ValueError):
            return None
        if not isinstance(summary, dict) or summary.get("iterations") != planned_iterations(self.cfg):
            return None
        if self._check_same_run().get("iterations") != self.cfg.iterations:
            return None  # resumed for another length since that end, and cut off: the folder's run has not ended
        if self._moved:
            return None
        trained_on = summary.get("demos_sha256")  # None: no demos, or a summary from before 2026-12-22
        if trained_on is not None:  # a file made again under the run's path: a sweep must not count the run as done
            try:
                given = demos_fingerprint(self._load_demos())
            except FileNotFoundError:  # removed since the run ended: nothing to mistake for its demos
                return summary
            self._refuse_other_demos(given, trained_on)
        return summary

    def _load_demos(self) -> Optional[list[dict]]:
        cfg = self.cfg
        if not cfg.algo.reads_demos():
            return None
        try:
            demos = load_demos(cfg.demos.path, cfg.task.name, cfg.task.mass_scale, cfg.task.size_scale)
        except FileNotFoundError as e:
            raise FileNotFoundError(f"{e}; {missing_demos_hint(cfg.task.name, cfg.demos.path)}") from None
        if cfg.algo.replays_demos():
            check_replayable(demos, f"demo file {cfg.demos.path}", cfg.task.name)
        return demos

    # -- checkpoints -----------------------------------------------------------
    def _state(self) -> dict:
        return {
            "iteration": self.iteration, "env_steps": self.env_steps, "wall_time": self.wall_time,
            "history": self.history, "started": self.started, "policy": self.agent.policy_record(),
            "agent": self.agent.state_dict(), "torch_rng": torch.get_rng_state(),
            "env_rng": self.env.rng_state(), "eval_env_rng": self.eval_env.rng_state(),
            "wandb_id": self.log.wandb_id, "update_threads": self.update_threads,
            "demos_sha256": self.demos_sha256, "versions": self.versions,
        }

    def _refuse_other_demos(self, given: str, trained_on: str) -> None:
        if given != trained_on:
            raise RunRefused(f"resume=true in {self.run_dir}, but the demos in {self.cfg.demos.path} are not those "
                             "the run trained on (their observations, actions, rewards or initial states differ: "
                             f"SHA-256 {given[:12]}..., the run's {trained_on[:12]}...): give it the "
                             "demos it trained on, or start a new run in another folder")

    def _restore(self, path: Path, state: dict) -> Optional[str]:
        trained_on = state.get("demos_sha256")  # None: no demos, or a checkpoint from before 2026-12-21
        if trained_on is None and self._moved:  # no record of the contents: the demos must not have moved
            raise RunRefused(f"resume=true in {self.run_dir}, but the config differs from the saved one in: "
                             f"{', '.join(self._moved)} (a checkpoint from before dexrl recorded the demos' "
                             "contents: give the path the run started with)")
        if trained_on is not None:
            self._refuse_other_demos(self.demos_sha256, trained_on)
        self.iteration, self.env_steps, self.wall_time = state["iteration"], state["env_steps"], state["wall_time"]
        self.history, self.started = state["history"], state["started"]
        self.versions = state.get("versions")  # None: a checkpoint from before 2026-12-22
        try:
            self.agent.load_state_dict(state["agent"])
        except (KeyError, RuntimeError, TypeError, ValueError) as e:  # another algorithm's, or another task's sizes
            raise ValueError(f"checkpoint {path} does not fit this run's {self.cfg.algo.name} agent on "
                             f"{self.cfg.task.name} ({first_line(e)}): it holds another run's state (or one an "
                             f"older dexrl wrote for another agent); "
                             f"{unusable_checkpoint_fix(path)}") from None
        torch.set_rng_state(state["torch_rng"])
        self.env.set_rng_state(state["env_rng"])
        self.eval_env.set_rng_state(state["eval_env_rng"])
        self.update_threads = state.get("update_threads", self.update_threads)  # older checkpoints: threads' count
        return state["wandb_id"]

    def checkpoint(self) -> None:
        self.log.sync()
        save_checkpoint(self.checkpoint_dir, self.iteration, self._state())

    # -- the loop --------------------------------------------------------------
    def _pretrain_rollouts(self) -> EpisodeStats:
        """One iteration's sampled episodes of the policy as pretraining left it; their env steps count."""
        stats = episode_stats(self.sampler.sample())
        self.env_steps += int(stats.lengths.sum())
        return stats

    def _evaluate(self) -> dict:
        """The mean policy's success on eval.episodes fresh episodes. An evaluation off the eval.every schedule
        (at a last iteration that is not a multiple of it) draws from copies of the generators, torch's and the
        eval env's, so that a run extended past that end goes on as one asked for the full length at once."""
        if self._on_eval_schedule(self.iteration):
            stats = evaluate(self.eval_env, self.agent.actor, self.cfg.eval.episodes)
        else:
            eval_env_rng = self.eval_env.rng_state()
            with torch.random.fork_rng(devices=[]):
                stats = evaluate(self.eval_env, self.agent.actor, self.cfg.eval.episodes)
            self.eval_env.set_rng_state(eval_env_rng)
        return {"eval/success_rate": stats.success_rate, "eval/return": stats.mean_return}

    def _on_eval_schedule(self, iteration: int) -> bool:
        return iteration == 0 or on_schedule(iteration, self.cfg.eval.every)  # after BC: always evaluated

    def _record(self, metrics: dict) -> None:
        metrics = {"iteration": self.iteration, "env_steps": self.env_steps, **metrics}
        self.history.append(metrics)
        self.log.log({k: v for k, v in metrics.items() if k != "iteration"}, step=self.iteration)

    def _due(self, every: int) -> bool:
        return self.iteration == self.cfg.iterations or on_schedule(self.iteration, every)

    def _learning(self, step, data) -> dict:
        """The agent learning from data, on all the run's cores: MuJoCo is idle meanwhile."""
        start = time.perf_counter()
        torch.set_num_threads(self.update_threads)
        try:
            return step(data)
        finally:
            torch.set_num_threads(self.cfg.torch_threads)
            self._learning_time += time.perf_counter() - start

    def _sample(self):
        """The iteration's episodes; an agent with observe() learns from each round as it comes."""
        observe = getattr(self.agent, "observe", None)
        return self.sampler.sample(None if observe is None else lambda episodes: self._learning(observe, episodes))

    def run(self) -> dict:
        """Train to the planned iteration and write the summary. If anything fails on the way, the run's
        W&B run is finished as failed and its folder released (what is written stays), then the error
        goes on: the next run in this process (a sweep's next job) starts afresh."""
        if self.finished is not None:
            return self.finished
        stop = StopOnSignal()
        try:
            with stop:
                self._train(stop)
                summary = self.finish()
                stop.safe_point(lambda: None, due=False)  # a signal while finishing: it acts on the ended run
            return summary
        except BaseException:  # told to stop (SIGTERM, submitit's requeue): cut off, to be resumed; else failed
            self._release(failed=stop.acted is None, preempted=stop.acted is not None)
            raise

    def _train(self, stop: StopOnSignal) -> None:
        """The loop; at the end of every iteration, if a signal asked the run to stop, a checkpoint
        and then the signal's own action (stop.py)."""
        cfg = self.cfg
        iterations = planned_iterations(cfg)
        if not self.started or self.iteration < iterations:  # work to do here: these versions do it
            self.versions = package_versions()
        if not self.started:
            start = time.perf_counter()
            metrics = self.agent.pretrain(self._pretrain_rollouts)
            metrics.update(self._evaluate())
            self.wall_time += time.perf_counter() - start
            self.started = True
            self._record(metrics)
            stop.safe_point(self.checkpoint)
        bar = tqdm(total=iterations, initial=self.iteration, disable=not cfg.progress, desc=cfg.task.name,
                   dynamic_ncols=True)
        while self.iteration < iterations:
            start, self._learning_time = time.perf_counter(), 0.0
            batch = self._sample()
            sample_time = time.perf_counter() - start - self._learning_time
            stats = episode_stats(batch)
            self.iteration += 1
            self.env_steps += int(stats.lengths.sum())
            metrics = {"train/success_rate": stats.success_rate, "train/return": stats.mean_return,
                       "time/steps_per_s": self.sampler.env_steps_per_call / sample_time,
                       "time/sample_s": sample_time}
            metrics.update(self._learning(self.agent.update, batch))
            if self._due(cfg.eval.every):
                metrics.update(self._evaluate())
            self.wall_time += time.perf_counter() - start
            metrics["time/iteration_s"] = time.perf_counter() - start
            self._record(metrics)
            bar.update(1)
            bar.set_postfix(success=f"{stats.success_rate:.2f}", ret=f"{stats.mean_return:.0f}",
                            sps=f"{metrics['time/steps_per_s']:.0f}")
            stop.safe_point(self.checkpoint, self._due(cfg.checkpoint_every))
        bar.close()

    def finish(self) -> dict:
        last_eval = next((r["eval/success_rate"] for r in reversed(self.history) if "eval/success_rate" in r), None)
        summary = {
            "task": self.cfg.task.name, "algo": self.cfg.algo.name, "reward": self.cfg.reward.type,
            "seed": self.cfg.seed, "iterations": self.iteration,
            "iterations_to_90": first_iteration_reaching(self.history, "train/success_rate"),
            # the evaluations on the eval.every schedule and the last: not an earlier end's, if it was extended
            "iterations_to_90_eval": first_iteration_reaching(
                [r for r in self.history if self._on_eval_schedule(r["iteration"]) or r["iteration"] == self.iteration],
                "eval/success_rate"),
            "final_success_rate": last_eval, "env_steps": self.env_steps, "wall_time_s": self.wall_time,
            "trajectories_per_iter": self.cfg.trajectories_per_iter, "horizon": TASKS[self.cfg.task.name].horizon,
            # a resume that ran nothing (cut off after its last checkpoint) keeps the versions that did the work
            "demos_sha256": self.demos_sha256, "versions": self.versions or package_versions(),
        }
        write_atomically(self.run_dir / POLICY_FILE, lambda f: torch.save(self.agent.policy_record(), f))
        write_text_atomically(self.run_dir / SUMMARY_FILE, json.dumps(summary, indent=1))
        self._release()
        return summary

    def _release(self, failed: bool = False, preempted: bool = False) -> None:
        """Close the logs (the W&B run marked failed or preempted if so), the sampler and the run folder's lock;
        once (a signal may stop a run that has just finished)."""
        if self._released:
            return
        self._released = True
        self.log.close(failed, preempted)
        self.sampler.shutdown()
        self._lock.close()
