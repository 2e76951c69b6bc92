"""Typed configs: one dataclass per Hydra group, registered as schemas.

The CLI registers them with Hydra (dexrl.cli._hydra), which checks every key and type against them at start, so a misspelt key or a
wrong type fails before any work. The experiment and tools take these plain
dataclasses, so they run from Python without Hydra:

    Experiment(ExperimentConfig(task=TaskConfig("pen"), reward=RewardConfig("sparse"),
                                demos=DemosConfig(name="expert", path="data/pen-expert-v0.hdf5")), run_dir)

Their defaults are the paper's DAPG (algo PolicyGradientConfig()), which reads demos.
"""

import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any, ClassVar, Optional


@dataclass
class TaskConfig:
    name: str = "door"
    mass_scale: Any = 1.0  # a number, or [low, high] drawn at every reset (ensemble training)
    size_scale: Any = 1.0

    def check(self) -> None:
        """Refuse an unknown task or a bad scale, naming the key (task.mass_scale, ...)."""
        from .envs import check_scales  # here, not at the top: the report reads configs without MuJoCo and torch

        check_scales(self.name, self.mass_scale, self.size_scale, names=("task.mass_scale", "task.size_scale"))


@dataclass
class GridConfig:
    """dexrl-eval grid.mass=[0.5,1,1.5] grid.size=[0.8,1,1.2]: success on every mass x size scaling."""

    mass: list[float] = field(default_factory=list)  # empty (with size given): the task's mass_scale
    size: list[float] = field(default_factory=list)  # empty (with mass given): the task's size_scale


@dataclass
class RenderConfig:
    """dexrl-eval video=true: how episodes are filmed."""

    episodes: int = 1  # videos, one episode each (the evaluation's first episodes)
    width: int = 640  # pixels, multiples of 16
    height: int = 480
    camera: str = "vil_camera"  # a camera of the task's model; "": the free camera
    fps: int = 100  # 100: real time (one frame per 0.01 s control step)
    shadows: bool = True  # false: about 3x faster with software OpenGL


@dataclass
class RewardConfig:
    type: str = "shaped"  # shaped | sparse


@dataclass
class EvalConfig:
    """dexrl-eval: roll out a policy with its mean action."""

    task: TaskConfig = field(default_factory=TaskConfig)
    policy: str = "???"  # a dexrl policy file, checkpoint or run folder, or an mjrl pickle
    episodes: int = 100
    seed: int = 0
    reward: RewardConfig = field(default_factory=RewardConfig)  # reward=shaped|sparse, as in training
    num_envs: int = 0  # 0: min(episodes, 100); the episodes a seed gives depend on it
    threads: int = 0  # MuJoCo threads, 0: all cores
    stochastic: bool = False  # sample actions instead of the mean
    torch_threads: int = 1
    grid: GridConfig = field(default_factory=GridConfig)  # robustness grid instead of one evaluation
    video: bool = False  # also film episodes (render.*) to MP4 in the run folder
    render: RenderConfig = field(default_factory=RenderConfig)


@dataclass
class ReplayConfig:
    """dexrl-demos replay: re-run recorded demonstrations' actions in the env."""

    task: TaskConfig = field(default_factory=TaskConfig)
    path: str = "???"  # a hand_dapg pickle, a dexrl/Minari HDF5 file, or a Minari dataset id (D4RL/door/human-v2)
    skip: int = 0  # leading steps left out of both returns (recordings start before init_state_dict)
    threads: int = 0  # MuJoCo threads, 0: all cores


@dataclass
class GenerateConfig:
    """dexrl-demos generate: successful episodes of an expert's mean action plus uniform action noise."""

    task: TaskConfig = field(default_factory=lambda: TaskConfig("hammer"))
    policy: str = "???"  # a dexrl policy file, checkpoint or run folder, or an mjrl pickle
    episodes: int = 25  # successful episodes kept
    noise: float = 0.1  # U[-noise, noise] added to each actuator at each step, in noise_units
    noise_units: str = "actuator"  # actuator: its own units (rad, m; the paper); action: the normalized action
    seed: int = 0
    out: str = ""  # the HDF5 file to write; "": <run folder>/<task>-expert-v0.hdf5
    max_attempts: int = 0  # episodes rolled out at most; 0: 20 * episodes
    threads: int = 0  # MuJoCo threads, 0: all cores
    torch_threads: int = 1


@dataclass
class DemosConfig:
    name: str = "human"  # what they are (human, expert, none): reports keep runs on different demos apart
    source: str = "file"  # file (hand_dapg pickle, dexrl/Minari HDF5, or a Minari id) | none
    path: Optional[str] = None


PAPER_DEMOS = ("human", "none")  # demos.name of the paper's runs: its human demonstrations, or none


class RunNameRefused(ValueError):
    """A part of a run's folder name that is no plain name."""


RUN_NAME_KEYS = ("task.name", "algo.name", "reward.type", "demos.name")  # the settings a run's folder name is made of


def check_plain_name(key: str, name) -> None:
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", str(name)):
        raise RunNameRefused(f"{key} must be a plain name (letters, digits, _, - and .; it names the run's "
                             f"folder), got {name!r}")


def run_name(task: str, algo: str, reward: str, demos: str) -> str:
    """A run's folder name: <task>-<algo>-<reward>, plus -<demos>demos unless they are the paper's; each a
    plain name (a / would nest the run where dexrl-report and a sweep's resume do not look for it, and
    algo.name=../../../x put it outside outputs/)."""
    for key, name in zip(RUN_NAME_KEYS, (task, algo, reward, demos)):
        check_plain_name(key, name)
    suffix = "" if demos in PAPER_DEMOS else f"-{demos}demos"
    return f"{task}-{algo}-{reward}{suffix}"


def demos_read(algo: Mapping, demos: str) -> str:
    """demos (a demos.name) if the algorithm config reads demonstrations, else none: what a run's folder names.
    A key of no family (+algo.x=1) is left out here, so that the folder resolves: the run refuses it by name."""
    algo = dict(algo)
    family = max(ALGO_CONFIGS, key=lambda cls: len(algo.keys() & _field_names(cls)))
    own = {k: v for k, v in algo.items() if k in _field_names(family)}
    return demos if family(**{**family.saved_before, **own}).reads_demos() else "none"


def _field_names(cls) -> set[str]:
    return {f.name for f in fields(cls)}


def saved_demos_name(demos: dict) -> str:
    """demos.name of a saved config; saved before that key existed: none if it had no demos, else human."""
    if demos.get("name"):
        return str(demos["name"])
    return "none" if demos.get("source") == "none" else "human"


@dataclass
class PolicyGradientConfig:
    """NPG, BC and DAPG: one family (BC pretraining, then natural-gradient steps on eq. 6)."""

    # the run's top-level settings that change what this family learns (the report tells runs apart by them)
    run_settings: ClassVar[tuple[str, ...]] = ("trajectories_per_iter",)
    saved_before: ClassVar[dict] = {}  # settings added since runs were first saved, as those runs did them

    name: str = "dapg"
    rl: bool = True  # False: behaviour cloning only
    # policy (docs/algorithms.md: (32, 32) tanh, log-std 0 with a floor of -3)
    hidden_sizes: list[int] = field(default_factory=lambda: [32, 32])
    init_log_std: float = 0.0
    min_log_std: float = -3.0
    # behaviour cloning (0 epochs: none)
    bc_epochs: int = 5
    bc_batch_size: int = 32
    bc_lr: float = 1e-3
    bc_loss: str = "nll"  # nll: the paper's maximum likelihood; mse: the released code
    bc_candidates: int = 1  # > 1: keep the clone whose sampled episodes succeed most (not in the paper)
    # natural policy gradient
    step_size: float = 0.05
    step_rule: str = "eq4"  # eq4: sqrt(delta / g'F^-1 g) (paper and mjrl); kl: sqrt(2 delta / ...)
    damping: float = 1e-4
    cg_iters: int = 10
    cg_init: str = "zero"  # zero: CG from x0 = 0 (spec, mjrl 2018); gradient: from x0 = g (later mjrl)
    cg_stop: str = "relative"  # relative: r.r <= 1e-10 g.g before each CG iteration; absolute: r.r < 1e-10 after (mjrl)
    gamma: float = 0.995
    gae_lambda: float = 0.97
    whiten_advantages: bool = True  # (A - mean) / (std + 1e-6), as mjrl; false: the raw GAE advantages in eq. 6
    # every sampled reward equal: zero (no RL term), or whiten: kept, as whiten_advantages has them (mjrl)
    flat_advantages: str = "zero"
    # demo term of eq. 6 (lam0 = 0: NPG)
    lam0: float = 0.1
    lam1: float = 0.95
    weighting: str = "paper"  # paper: lam0 lam1^k max A; constant: lam0 lam1^k (released code)
    # value baseline
    value_epochs: int = 2
    value_batch_size: int = 64
    value_lr: float = 1e-3
    value_weight_decay: float = 1e-3

    def reads_demos(self) -> bool:
        """BC pretraining or the demo term of eq. 6 read demonstrations."""
        return self.bc_epochs > 0 or (self.rl and self.lam0 > 0)

    def replays_demos(self) -> bool:
        """BC and eq. 6 read the recorded pairs; nothing is replayed."""
        return False


@dataclass
class DDPGConfig:
    """DDPG and DDPGfD: one family (DDPGfD = DDPG + demos kept in the buffer, prioritized replay, n-step, L2).

    DDPG's values are Lillicrap et al.'s; neither the DAPG paper nor Večerík et
    al. give DDPGfD's, so those in conf/algo/ddpgfd.yaml are ours (PER as in
    Schaul et al.).
    """

    # num_envs too: an agent learns after each round of num_envs episodes
    run_settings: ClassVar[tuple[str, ...]] = ("trajectories_per_iter", "num_envs")
    # settings added since runs were first saved, as those runs did them (not the new defaults)
    saved_before: ClassVar[dict] = {"l2_biases": True}

    name: str = "ddpg"
    rl: bool = True  # False: pretraining on the demos only
    hidden_sizes: list[int] = field(default_factory=lambda: [400, 300])  # actor and critic
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    gamma: float = 0.99
    tau: float = 1e-3  # target networks move tau of the way each gradient step
    batch_size: int = 64
    buffer_size: int = 1_000_000  # agent transitions kept (the demos come on top)
    update_to_data: float = 1.0  # gradient steps per env step collected
    noise: str = "ou"  # ou: Ornstein-Uhlenbeck | gaussian: independent per step
    noise_sigma: float = 0.2
    ou_theta: float = 0.15
    ou_dt: float = 0.01  # the OU process's time step (torchrl's and OpenAI baselines'); 1: one unit per env step
    actor_l2: float = 0.0  # L2 term actor_l2 / 2 * |W|² on the layers' weights, weight decay
    critic_l2: float = 1e-2
    l2_biases: bool = False  # true: the L2 terms take the biases too (dexrl before 2026-12-21)
    # DDPGfD's parts
    demos_in_buffer: bool = False  # demo transitions (replayed with the run's reward) kept in the buffer
    prioritized: bool = False  # p = δ² + per_eps (+ demo_bonus), sampled ∝ p^per_alpha, IS weights ^per_beta
    per_alpha: float = 0.6
    per_beta: float = 0.4  # fixed for the whole run (Schaul et al. anneal it to 1)
    per_eps: float = 1e-6
    demo_bonus: float = 1.0
    per_weights: str = "normalised"  # Σ w·loss / Σ w (torchrl's reduction) | mean: mean(w·loss) (Schaul et al.)
    n_step: int = 1  # > 1: a critic term on n-step targets, weighted nstep_weight
    nstep_weight: float = 0.0
    pretrain_steps: int = 0  # gradient steps on the demos alone before interaction

    def reads_demos(self) -> bool:
        return self.demos_in_buffer

    def replays_demos(self) -> bool:
        """The demos' actions are replayed in the env (from their initial states) to fill the buffer."""
        return self.demos_in_buffer


ALGO_CONFIGS = (PolicyGradientConfig, DDPGConfig)  # the algorithm families


def saved_algo_config(algo: dict):
    """The typed config of a saved run's algo section (config.json): the family whose fields it holds."""
    for cls in ALGO_CONFIGS:
        if set(algo) <= _field_names(cls):
            return cls(**{**cls.saved_before, **algo})
    raise ValueError(f"saved algo config {algo.get('name')!r} fits no algorithm family")


def algo_run_settings(algo: dict) -> tuple[str, ...]:
    """The top-level settings that change what a saved run's algorithm family learns."""
    try:
        return saved_algo_config(algo).run_settings
    except (TypeError, ValueError):
        return PolicyGradientConfig.run_settings


def completed_algo(algo: dict) -> dict:
    """A saved algo section with the settings added since it was saved, as the run did them (the family's
    saved_before, else their defaults).

    Of no known algorithm family: as recorded."""
    try:
        return asdict(saved_algo_config(algo))
    except (TypeError, ValueError):
        return algo


def recorded_demos_name(config: dict) -> str:
    """demos.name of a saved run; none if its algorithm read no demos (older runs recorded the default)."""
    demos = saved_demos_name(config.get("demos") or {})
    try:
        reads = saved_algo_config(dict(config.get("algo") or {})).reads_demos()  # its family's, strictly
    except (TypeError, ValueError):
        return demos  # an algo section of no known family: trust what was recorded
    return demos if reads else "none"


def thread_checks(cfg) -> list[tuple]:
    """refuse_bad_values' checks of a config's MuJoCo threads and, where it has them, torch threads."""
    checks = [(cfg.threads >= 0, "threads", ">= 0 (0: all cores)", cfg.threads)]
    if hasattr(cfg, "torch_threads"):
        checks.append((cfg.torch_threads >= 1, "torch_threads", ">= 1", cfg.torch_threads))
    return checks


def finite_checks(prefix: str, section) -> list[tuple]:
    """refuse_bad_values' checks that each float setting of a config section is finite: inf and nan pass some
    bounds (a learning rate > 0) and would then make every update non-finite."""
    return [(math.isfinite(value), f"{prefix}.{f.name}", "a finite number", value)
            for f in fields(section) if isinstance(value := getattr(section, f.name), float)]


def memory_check(key: str, value, needed_bytes: float) -> tuple:
    """The refuse_bad_values check that a size setting asks for no more memory than this machine has."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return (needed_bytes <= total, key,
            f"small enough for this machine's {total / 2**30:.1f} GiB of memory (this needs at least "
            f"{needed_bytes / 2**30:,.1f} GiB)",
            value)


def mlp_memory(hidden_sizes: Sequence[int], inputs: int, outputs: int) -> float:
    """Bytes of an MLP's float32 weights, gradients and two Adam moments."""
    sizes = [inputs, *hidden_sizes, outputs]
    return 16.0 * sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))


def seed_check(seed: int) -> tuple:
    """The refuse_bad_values check of a seed: numpy, torch and the env's streams all take it (the evaluation env seed
    + 1_000_003)."""
    return (0 <= seed < 2**32, "seed", "an integer in [0, 2**32)", seed)


def fixed_scale(key: str, scale, why: str) -> float:
    """A task's mass or size scale that must be one value, not a [low, high] range: why says what to do."""
    if not isinstance(scale, (int, float)):
        raise ValueError(f"{key} is a range ({scale}): {why}")
    return float(scale)


def one_of(key: str, value, choices: Sequence[str]) -> tuple:
    """The refuse_bad_values check that value is one of choices."""
    return (value in choices, key, " or ".join(choices), value)


def refuse_bad_values(checks: list[tuple]) -> None:
    """Raise for the first (ok, key, expected, got) that is not ok, naming the key and what was expected."""
    for ok, key, expected, got in checks:
        if not ok:
            raise ValueError(f"{key} must be {expected}, got {got!r}")


@dataclass
class EvalSettings:
    every: int = 5  # iterations between mean-policy evaluations (0: after BC and at the end only)
    episodes: int = 100


@dataclass
class ExperimentConfig:
    task: TaskConfig = field(default_factory=TaskConfig)
    algo: Any = field(default_factory=PolicyGradientConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    demos: DemosConfig = field(default_factory=DemosConfig)
    eval: EvalSettings = field(default_factory=EvalSettings)
    seed: int = 0
    iterations: int = 100
    trajectories_per_iter: int = 200
    num_envs: int = 0  # simulations in the sampling env; 0: trajectories_per_iter (one round)
    threads: int = 0  # the run's cores: MuJoCo threads while sampling, torch threads while updating; 0: all
    torch_threads: int = 1
    checkpoint_every: int = 5
    resume: bool = False
    wandb: bool = True  # an offline W&B run in the run folder (wandb sync later)
    progress: bool = True
