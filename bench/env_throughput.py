"""Env steps per second on one ADROIT task: dexrl against the physical limit and its peers.

One run measures, side by side, with the same (32, 32) tanh MLP policy (random
init, tanh on the output so actions lie in [-1, 1]):

  (a)  limit:    bare ``mujoco.rollout.Rollout(nthread=os.cpu_count())`` replaying,
                 open loop, the policy's own actions recorded on dexrl's env
                 (same per-simulation models, same initial states; the replay
                 is checked to reproduce dexrl's states); env steps = mj_steps / 5
  (a1) one core:  the same replay with ``Rollout(nthread=1)``: (a) / (a1) is
                 the physics' speed-up from all cores over one
  (a') batch:    the same replay as a Python loop of ``Batch.step(nstep=5)`` on
                 dexrl's own Batch (its bound fields), no observation, reward or
                 torch: what stepping closed loop, one call of 5 mj_steps per
                 env step, costs MuJoCo itself (bench/sim_switching.py: why)
  (b)  dexrl:    ``make_env(task, num_envs=N)`` sampled by dexrl's ``EpisodeSampler``
                 (torchrl's ``Collector``, N * 200 frames per batch, the options
                 dexrl trains with)
  (c)  gym loop: ``gymnasium.make("AdroitHandDoor-v1")``, one obs at a time, numpy policy
  (d)  GymEnv:   torchrl ``GymEnv("AdroitHandDoor-v1")`` and ``Collector``, frames_per_batch 200
  (e)  async:    gymnasium ``AsyncVectorEnv``, one worker process per core, each
                 worker stepping k envs (k = 1: the plain one-env-per-process
                 vector env; k > 1: each worker's env is a SyncVectorEnv of k),
                 numpy policy over the whole batch in the main process

Every configuration is built and warmed up first (construction excluded),
then timed for ``--seconds`` once per round in ``--repeats`` interleaved
rounds (order rotated each round), so that the machine's drift in speed falls
on all configurations alike; the table reports the median over rounds, and the
ratios are also given as medians of per-round ratios. Each measurement waits
for a quiet machine and is retried if other processes used CPU meanwhile; a
single-thread speed probe before each one records the drift. Torch runs on one
thread so that MuJoCo's threads get the cores.

    .venv/bin/python bench/env_throughput.py --task door --out docs/benchmarks.md run.json
    .venv/bin/python bench/env_throughput.py --from-json run.json --out docs/benchmarks.md  # re-render only
    .venv/bin/python bench/env_throughput.py --skip a "a'" b c d e --limit-nbatch --batch-nbatch --profile 64
                                            # only where (b)'s time goes: breakdown and cProfile
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import statistics
import sys
import time
import warnings
from pathlib import Path
from typing import Callable

import gymnasium as gym
import numpy as np
import torch
from torch import nn

FRAME_SKIP = 5
HORIZON = 200  # env steps per chunk of (a), (a'), (c), (e): door's, hammer's and relocate's horizon
GYM_IDS = {"door": "AdroitHandDoor-v1", "hammer": "AdroitHandHammer-v1",
           "pen": "AdroitHandPen-v1", "relocate": "AdroitHandRelocate-v1"}
BEGIN, END = "<!-- env_throughput:begin -->", "<!-- env_throughput:end -->"


# -- policy -------------------------------------------------------------------
def make_net(obs_dim: int, act_dim: int, seed: int) -> nn.Module:
    """(32, 32) tanh MLP, random init, tanh on the output: actions in [-1, 1]."""
    from torchrl.modules import MLP

    torch.manual_seed(seed)
    net = MLP(in_features=obs_dim, out_features=act_dim, num_cells=[32, 32],
              activation_class=nn.Tanh, activate_last_layer=True)
    return net.requires_grad_(False).eval()


class Float32(nn.Module):
    """Gymnasium's ADROIT observations are float64; the policy is float32."""

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net = net

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs.to(torch.float32))


def td_policy(net: nn.Module, cast: bool = False):
    from tensordict.nn import TensorDictModule

    return TensorDictModule(Float32(net) if cast else net, in_keys=["observation"], out_keys=["action"])


class NumpyPolicy:
    """The same network in numpy (float32), for one observation or a batch."""

    def __init__(self, net: nn.Module):
        layers = [m for m in net.modules() if isinstance(m, nn.Linear)]
        self.params = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in layers]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        for w, b in self.params:
            x = np.tanh(x @ w + b)
        return x


# -- timing -------------------------------------------------------------------
_TICK = os.sysconf("SC_CLK_TCK")


def _system_busy() -> float:
    """Busy CPU seconds of the whole machine since boot (/proc/stat; steal counts as busy)."""
    v = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    total = sum(v[:8])  # user nice system idle iowait irq softirq steal (guest is inside user)
    return (total - v[3] - v[4]) / _TICK


def _own_cpu() -> float:
    """CPU seconds of this process (all its threads) and its live child processes (vector-env workers)."""
    import multiprocessing

    pids = [os.getpid()] + [c.pid for c in multiprocessing.active_children()]
    total = 0
    for pid in pids:
        try:
            f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(f[11]) + int(f[12])  # utime, stime
        except (OSError, IndexError, ValueError):
            pass
    return total / _TICK


class Monitor:
    """CPU used on the machine by other processes while a measurement runs, in cores."""

    def __enter__(self):
        self.busy0 = _system_busy()
        self.own0, self.t0 = _own_cpu(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        wall = time.perf_counter() - self.t0
        self.foreign = max(0.0, (_system_busy() - self.busy0) - (_own_cpu() - self.own0)) / wall
        return False


def wait_quiet(threshold: float, max_wait: float) -> float:
    """Wait (up to max_wait s) for a 2 s window in which other processes use < threshold cores."""
    t0 = time.perf_counter()
    while True:
        with Monitor() as m:
            time.sleep(2.0)
        if m.foreign < threshold or time.perf_counter() - t0 > max_wait:
            return m.foreign
        time.sleep(3.0)


def warm(chunk: Callable[[], int], seconds: float) -> None:
    t0 = time.perf_counter()
    chunk()
    while time.perf_counter() - t0 < seconds:
        chunk()


def measure_once(chunk: Callable[[], int], seconds: float, warmup: float, max_foreign: float = 0.1,
                 retries: int = 4, max_wait: float = 300.0) -> tuple[float, float]:
    """Env steps per second of repeated calls to chunk (which returns its env steps), for seconds.

    An attempt during which other processes used more than max_foreign cores is
    retried (up to retries times, each after waiting for a quiet machine); the
    least disturbed attempt is kept. Returns (rate, foreign load in cores).
    """
    best = None
    for attempt in range(retries + 1):
        wait_quiet(max_foreign, max_wait)
        warm(chunk, warmup)
        steps = 0
        with Monitor() as m:
            t0 = time.perf_counter()
            while True:
                steps += chunk()
                elapsed = time.perf_counter() - t0
                if elapsed >= seconds:
                    break
        if best is None or m.foreign < best[1]:
            best = (steps / elapsed, m.foreign)
        if m.foreign <= max_foreign:
            break
        print(f"    (disturbed: other processes used {m.foreign:.2f} cores"
              f"{'; retrying' if attempt < retries else ''})", flush=True)
    return best


class SpeedProbe:
    """Fixed single-thread work (mj_step on the task's model, zero control): the machine's speed now.

    The VM's speed drifts (host contention invisible from inside: no steal
    time, no foreign load), so each measurement is paired with a probe.
    """

    def __init__(self, task: str, seconds: float = 0.3):
        import mujoco

        from dexrl.envs.model import load_model

        self.mujoco, self.model, self.seconds = mujoco, load_model(task), seconds
        self.data = mujoco.MjData(self.model)

    def __call__(self) -> float:
        mj, m, d = self.mujoco, self.model, self.data
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < self.seconds:
            mj.mj_resetData(m, d)
            for _ in range(100):
                mj.mj_step(m, d)
            steps += 100
        return steps / (time.perf_counter() - t0)


# -- (a) limit and (a') bare Batch --------------------------------------------
class Replay:
    """The policy's actions on dexrl's env, recorded for an open-loop replay."""

    def __init__(self, task: str, nbatch: int, net: nn.Module, seed: int):
        import mujoco
        from torchrl.envs.utils import step_mdp

        from dexrl.envs import make_env

        env = make_env(task, num_envs=nbatch, reward="shaped", seed=seed)
        policy = td_policy(net)
        td = env.reset()
        self.env = env
        self.rows = env.batch.state.copy()  # mjSTATE_INTEGRATION rows after the reset
        self.models = [env.batch.get_model(i) for i in range(nbatch)]
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.spec = spec
        init, warm = [], []
        for i, m in enumerate(self.models):
            d = env.batch.get_data(i)
            s = np.empty(mujoco.mj_stateSize(m, spec))
            mujoco.mj_getState(m, d, s, spec)
            init.append(s)
            warm.append(d.qacc_warmstart.copy())
        self.init, self.warm = np.stack(init), np.stack(warm)
        actions = []
        with torch.no_grad():
            for _ in range(HORIZON):
                td = env.step(policy(td))
                actions.append(td["action"].numpy().astype(np.float64))
                td = step_mdp(td)
        self.final_qpos = env._sim.qpos.copy()
        a = np.clip(np.stack(actions, 1), -1.0, 1.0)  # (nbatch, HORIZON, nu)
        self.ctrl_env = env._act_mid + a * env._act_rng  # per env step
        self.ctrl = np.repeat(self.ctrl_env, FRAME_SKIP, axis=1)  # per mj_step
        self.action_stats = (float(a.mean()), float(a.std()), float(np.abs(a).mean()))


def rollout_chunk(replay: Replay, nthread: int, chunk_size=None):
    import mujoco
    from mujoco import rollout

    nbatch, nstep = replay.ctrl.shape[:2]
    m0 = replay.models[0]
    runner = rollout.Rollout(nthread=nthread)
    datas = [mujoco.MjData(m0) for _ in range(max(nthread, 1))]
    state = np.empty((nbatch, nstep, mujoco.mj_stateSize(m0, replay.spec)))
    sensor = np.empty((nbatch, nstep, m0.nsensordata))

    def chunk() -> int:
        runner.rollout(replay.models, datas, replay.init, replay.ctrl, initial_warmstart=replay.warm,
                       state=state, sensordata=sensor, chunk_size=chunk_size)
        return nbatch * nstep // FRAME_SKIP

    chunk()
    d = mujoco.MjData(m0)
    qpos = []
    for i in range(nbatch):
        mujoco.mj_setState(replay.models[i], d, state[i, -1], replay.spec)
        qpos.append(d.qpos.copy())
    err = float(np.abs(np.stack(qpos) - replay.final_qpos).max())
    return chunk, runner.close, err


def batch_chunk(replay: Replay):
    b = replay.env.batch
    ctrl = b.bind("ctrl")
    nbatch = b.nsim

    def chunk() -> int:
        b.state[:] = replay.rows
        for t in range(HORIZON):
            ctrl[:] = replay.ctrl_env[:, t]
            b.step(nstep=FRAME_SKIP)
        return nbatch * HORIZON

    chunk()
    err = float(np.abs(replay.env._sim.qpos - replay.final_qpos).max())
    return chunk, err


# -- (b) dexrl + Collector, (d) GymEnv + Collector ----------------------------
def collector_chunk(env, policy, frames_per_batch: int):
    from torchrl.collectors import Collector

    collector = Collector(env, policy, frames_per_batch=frames_per_batch, total_frames=-1)
    it = iter(collector)

    def chunk() -> int:
        return next(it).numel()

    return chunk, collector.shutdown


def sampler_chunk(env, policy):
    """dexrl's own sampling: EpisodeSampler, a torchrl Collector with the options dexrl trains with."""
    from dexrl.collectors import EpisodeSampler

    sampler = EpisodeSampler(env, policy, episodes=env.num_envs)

    def chunk() -> int:
        sampler.sample()
        return sampler.env_steps_per_call

    return chunk, sampler.shutdown


# -- (c) gymnasium loop, (e) AsyncVectorEnv -----------------------------------
def gym_make(gym_id: str):
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    return gym.make(gym_id)


def gym_loop_chunk(gym_id: str, policy: NumpyPolicy, seed: int):
    env = gym_make(gym_id)
    obs = [env.reset(seed=seed)[0]]

    def chunk() -> int:
        o = obs[0]
        for _ in range(HORIZON):
            o, _, terminated, truncated, _ = env.step(policy(o))
            if terminated or truncated:
                o, _ = env.reset()
        obs[0] = o
        return HORIZON

    return chunk, env.close


class Grouped(gym.Env):
    """k envs of one worker as one gymnasium env: a SyncVectorEnv of k, same-step autoreset.

    Its (k, ...) outputs pass through AsyncVectorEnv (autoreset disabled there:
    the inner vector env resets its own finished envs). AsyncVectorEnv cannot
    merge per-worker arrays into its info dict, so the infos (door: success) are
    dropped: a small saving the one-env-per-worker configuration does not get.
    """

    def __init__(self, gym_id: str, k: int):
        from gymnasium.vector import AutoresetMode, SyncVectorEnv

        self.vec = SyncVectorEnv([lambda: gym_make(gym_id) for _ in range(k)],
                                 autoreset_mode=AutoresetMode.SAME_STEP)
        self.observation_space = self.vec.observation_space
        self.action_space = self.vec.action_space

    def reset(self, *, seed=None, options=None):
        return self.vec.reset(seed=seed, options=options)[0], {}

    def step(self, action):
        obs, reward, terminated, truncated, _ = self.vec.step(action)
        return obs, reward, terminated, truncated, {}

    def close(self):
        self.vec.close()


def async_chunk(gym_id: str, workers: int, k: int, policy: NumpyPolicy, seed: int):
    from gymnasium.vector import AsyncVectorEnv, AutoresetMode

    if k == 1:
        env = AsyncVectorEnv([lambda: gym_make(gym_id) for _ in range(workers)], copy=False,
                             autoreset_mode=AutoresetMode.SAME_STEP)
    else:
        env = AsyncVectorEnv([lambda: Grouped(gym_id, k) for _ in range(workers)], copy=False,
                             autoreset_mode=AutoresetMode.DISABLED)
    n = workers * k
    obs0, _ = env.reset(seed=seed)
    obs = [obs0]

    def chunk() -> int:
        o = obs[0]
        for _ in range(HORIZON):
            a = policy(o.reshape(n, -1))
            o, _, _, _, _ = env.step(a.reshape(o.shape[:-1] + (-1,)))
        obs[0] = o
        return n * HORIZON

    return chunk, env.close


# -- report -------------------------------------------------------------------
def machine() -> dict:
    import mujoco
    import tensordict
    import torchrl

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {"python": platform.python_version(), "mujoco": mujoco.__version__, "torch": torch.__version__,
                "torchrl": torchrl.__version__, "tensordict": tensordict.__version__, "numpy": np.__version__}
    try:
        import gymnasium
        import gymnasium_robotics
        versions.update(gymnasium=gymnasium.__version__, gymnasium_robotics=gymnasium_robotics.__version__)
    except ImportError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), "versions": versions}


def table(rows: list[dict], limit: float) -> str:
    out = ["| | configuration | envs | steps/s (median) | rounds | other load (cores) | probe (k mj_steps/s) "
           "| / limit |",
           "|---|---|---:|---:|---|---:|---|---:|"]
    for r in rows:
        reps = ", ".join(f"{x:,.0f}" for x in r["rates"])
        probe = ", ".join(f"{x / 1e3:.1f}" for x in r["probe"])
        out.append(f"| {r['id']} | {r['name']} | {r['num_envs']} | {r['median']:,.0f} | {reps} | "
                   f"{max(r['foreign_cores']):.2f} | {probe} | {r['median'] / limit:.2f} |")
    return "\n".join(out)


def ratios(rows: list[dict]) -> dict:
    """(b) best / (a) best, (b) / (a) at the same N, (b) best / (e) best, (a) / (a1) at each nbatch,
    and where (a') ran: (a') / (a) and (b) / (a') at its N.

    Each as the ratio of medians and as the median of the per-round ratios
    (the configurations of one round ran minutes apart, so that one pairs them
    under the same machine speed).
    """
    pick = lambda ident: [r for r in rows if r["id"] == ident]  # noqa: E731
    at = lambda ident, n: next((r for r in pick(ident) if r["num_envs"] == n), None)  # noqa: E731
    best = lambda rs: max(rs, key=lambda r: r["median"]) if rs else None  # noqa: E731

    def pair(x, y, **meta):
        rounds = [p / q for p, q in zip(x["rates"], y["rates"])]
        return {"value": x["median"] / y["median"], "rounds": rounds,
                "median_of_rounds": statistics.median(rounds), **meta}

    a, b, e = best(pick("a")), best(pick("b")), best(pick("e"))
    out = {}
    if a and b:
        out["b_best/a_best"] = pair(b, a, b=b["num_envs"], a=a["num_envs"])
        if at("a", b["num_envs"]):
            out["b_best/a_same_n"] = pair(b, at("a", b["num_envs"]), n=b["num_envs"])
        if at("b", 64) and at("a", 64) and b["num_envs"] != 64:
            out["b64/a64"] = pair(at("b", 64), at("a", 64), n=64)
    for a_n in pick("a"):
        n = a_n["num_envs"]
        if at("a1", n):
            out[f"a{n}/a1"] = pair(a_n, at("a1", n), n=n)
    for loop in pick("a'"):
        n = loop["num_envs"]
        if at("a", n):
            out[f"a'{n}/a{n}"] = pair(loop, at("a", n), n=n)
        if at("b", n):
            out[f"b{n}/a'{n}"] = pair(at("b", n), loop, n=n)
    if b and e:
        out["b_best/e_best"] = pair(b, e, b=b["num_envs"], e=e["num_envs"])
    return out


def ratio_text(rs: dict) -> str:
    fmt = lambda r: (f"**{r['value']:.2f}** (median of the per-round ratios {r['median_of_rounds']:.2f}; "  # noqa: E731
                     f"rounds {', '.join(f'{x:.2f}' for x in r['rounds'])})")
    lines = []
    if "b_best/a_best" in rs:
        r = rs["b_best/a_best"]
        lines.append(f"- (b) best (N={r['b']}) / (a) best (nbatch={r['a']}): {fmt(r)}; target >= 0.90")
    if "b_best/a_same_n" in rs:
        r = rs["b_best/a_same_n"]
        lines.append(f"- (b) / (a) at the same N={r['n']}: {fmt(r)}")
    if "b64/a64" in rs:
        lines.append(f"- (b) / (a) at N=64: {fmt(rs['b64/a64'])}")
    if "b_best/e_best" in rs:
        r = rs["b_best/e_best"]
        lines.append(f"- (b) best (N={r['b']}) / (e) best ({r['e']} envs): {fmt(r)}; target > 1")
    for key, r in rs.items():
        if key.startswith("a'"):  # before "/a1": at N=1 the key is a'1/a1
            lines.append(f"- (a') / (a) at N={r['n']}, MuJoCo stepping closed loop (5 mj_steps per call) "
                         f"against one open-loop rollout: {fmt(r)}")
        elif key.endswith("/a1"):
            lines.append(f"- (a) / (a1) at nbatch={r['n']}, the physics' speed-up from all cores over one: {fmt(r)}")
        elif key.startswith("b") and "/a'" in key:
            lines.append(f"- (b) / (a') at N={r['n']}, dexrl's env, policy and sampler against the bare loop: {fmt(r)}")
    return "\n".join(lines)


def write_markdown(path: Path, section: str, begin: str = BEGIN, end: str = END) -> None:
    """Replace the section between the begin and end markers in path (or append it), keeping the rest."""
    block = f"{begin}\n{section}\n{end}"
    if path.exists():
        text = path.read_text()
        if begin in text and end in text:
            head, rest = text.split(begin, 1)
            tail = rest.split(end, 1)[1]
            path.write_text(head + block + tail)
            return
        path.write_text(text.rstrip("\n") + f"\n\n{block}\n")  # no markers yet: append, keep the rest
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# Benchmarks\n\n{block}\n")


class _Timer:
    """Wraps a callable and accumulates its wall time."""

    def __init__(self, fn):
        self.fn, self.seconds, self.calls = fn, 0.0, 0

    def __call__(self, *a, **k):
        t0 = time.perf_counter()
        try:
            return self.fn(*a, **k)
        finally:
            self.seconds += time.perf_counter() - t0
            self.calls += 1


def profile_dexrl(task: str, num_envs: int, net: nn.Module, seconds: float, seed: int) -> str:
    """Where (b)'s time goes: a wall-time breakdown, then cProfile.

    The breakdown wraps, on this process's objects only, Batch.step (MuJoCo),
    AdroitEnv._step and _reset (dexrl's Python around it) and the policy; the
    rest of the wall time is torchrl's (Collector, step_and_maybe_reset,
    step_mdp, the batch buffer).
    """
    from dexrl.envs import make_env

    env = make_env(task, num_envs=num_envs, reward="shaped", seed=seed)
    policy = td_policy(net)
    chunk, close = sampler_chunk(env, policy)
    chunk()
    mj = _Timer(env.batch.step)
    env.batch.step = mj  # instance attribute: Batch.step for this env only
    step, reset = _Timer(env._step), _Timer(env._reset)
    env._step, env._reset = step, reset
    pol = _Timer(policy.module.forward)
    policy.module.forward = pol
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        steps += chunk()
    wall = time.perf_counter() - t0
    n = steps // num_envs
    us = lambda x: 1e6 * x / n  # noqa: E731
    lines = [f"(b) N={num_envs}, wall-time breakdown per batched env step ({n} steps, {steps / wall:,.0f} env steps/s):",
             f"  total                             {us(wall):8.1f} us",
             f"  Batch.step (MuJoCo, {env.batch.nthread} threads)     {us(mj.seconds):8.1f} us  "
             f"({mj.seconds / wall:.1%})",
             f"  AdroitEnv._step minus Batch.step  {us(step.seconds - mj.seconds):8.1f} us  "
             f"({(step.seconds - mj.seconds) / wall:.1%})",
             f"  AdroitEnv._reset ({reset.calls} calls)        {us(reset.seconds):8.1f} us  ({reset.seconds / wall:.1%})",
             f"  policy forward                    {us(pol.seconds):8.1f} us  ({pol.seconds / wall:.1%})",
             f"  rest (torchrl Collector / EnvBase) {us(wall - step.seconds - reset.seconds - pol.seconds):7.1f} us  "
             f"({(wall - step.seconds - reset.seconds - pol.seconds) / wall:.1%})"]
    prof = cProfile.Profile()
    steps, t0 = 0, time.perf_counter()
    prof.enable()
    while time.perf_counter() - t0 < seconds:
        steps += chunk()
    prof.disable()
    elapsed = time.perf_counter() - t0
    close()
    s = io.StringIO()
    s.write("\n".join(lines) + "\n\n")
    s.write(f"(b) N={num_envs} under cProfile: {steps / elapsed:,.0f} steps/s, {steps} steps in {elapsed:.1f} s\n")
    st = pstats.Stats(prof, stream=s)
    st.sort_stats("tottime").print_stats(25)
    st.sort_stats("cumulative").print_stats(40)
    return s.getvalue()


def markdown_section(args, info: dict, rows: list[dict], rs: dict, notes: list[str], prof_text) -> str:
    """The docs/benchmarks.md section: machine, command, table, ratios, notes, profile breakdown."""
    limits = [r["median"] for r in rows if r["id"] == "a"]
    md = table(rows, max(limits) if limits else max([r["median"] for r in rows], default=1.0))
    v = info["versions"]
    return "\n".join([
        f"## Env throughput: {args.task} (`bench/env_throughput.py`)",
        "",
        f"Machine: {info['cpu']}, {info['cores']} cores, {info['platform']}; "
        + ", ".join(f"{k} {x}" for k, x in v.items()) + ".",
        f"Load average at start {tuple(round(x, 2) for x in info['loadavg_start'])}, "
        f"at end {tuple(round(x, 2) for x in info['loadavg_end'])}.",
        "",
        f"Command: `{info['command']}`",
        "",
        f"Env steps per second, median of {args.repeats} interleaved rounds per configuration, each of whole "
        f"chunks (one chunk: {HORIZON} env steps of every simulation, the sampler's: one episode of each) for at "
        f"least {args.seconds:g} s (each configuration built and warmed up for at least {args.warmup:g} s "
        f"beforehand, and for at least one chunk and {min(args.warmup, 1.0):g} s again before each measurement); "
        f"one env step = {FRAME_SKIP} mj_steps. "
        "`other load`: the most CPU (in cores) other processes on the machine used during a kept "
        "measurement (a disturbed one is retried). `probe`: a single-thread mj_step speed probe run "
        "before each measurement's wait for a quiet machine and warm-up (the machine's speed drifts). "
        "`/ limit`: relative to the best (a).",
        "",
        md,
        "",
        ratio_text(rs),
        "",
        *[f"- {n}" for n in notes],
        *([] if prof_text is None else
          ["", "```", prof_text.split("\n\n", 1)[0], "```"]),
    ])


def write_outputs(args, info: dict, rows: list[dict], rs: dict, notes: list[str], prof_text) -> None:
    """Each --out file: .json gets the raw results, .md the section between the markers."""
    for out in map(Path, args.out):
        if out.suffix == ".json":
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps({"machine": info, "rows": rows, "ratios": rs, "notes": notes,
                                       "profile": prof_text}, indent=2))
        else:
            write_markdown(out, markdown_section(args, info, rows, rs, notes, prof_text))
        print(f"wrote {out}")


# -- main -----------------------------------------------------------------------
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="door", choices=sorted(GYM_IDS))
    p.add_argument("--seconds", type=float, default=10.0, help="seconds per measurement")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--warmup", type=float, default=2.0, help="seconds of warm-up per configuration")
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 8, 32, 64], help="(b) dexrl num_envs")
    p.add_argument("--limit-nbatch", type=int, nargs="*", default=[64, 128], help="(a) Rollout nbatch")
    p.add_argument("--rollout-chunk", type=int, help="Rollout chunk_size (default: mujoco's, nbatch/(10 nthread))")
    p.add_argument("--batch-nbatch", type=int, nargs="*", default=[64], help="(a') bare Batch.step nbatch")
    p.add_argument("--async-per-worker", type=int, nargs="*", default=[1, 8, 16],
                   help="(e) envs per worker; workers = os.cpu_count()")
    p.add_argument("--skip", nargs="*", default=[], choices=["a", "a1", "a'", "b", "c", "d", "e"])
    p.add_argument("--max-foreign", type=float, default=0.1,
                   help="retry a repeat if other processes used more cores than this meanwhile")
    p.add_argument("--retries", type=int, default=4)
    p.add_argument("--max-wait", type=float, default=300.0,
                   help="seconds to wait for a quiet machine before each repeat")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", nargs="+", default=[],
                   help=".md file(s) (the section between markers is replaced, the rest kept) and/or .json file(s)")
    p.add_argument("--profile", type=int, metavar="N", help="also cProfile (b) at num_envs N and print it")
    p.add_argument("--from-json", type=Path, metavar="JSON",
                   help="measure nothing: write --out from the results a run saved as JSON")
    args = p.parse_args(argv)
    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        run_args = p.parse_args(saved["machine"]["command"].split()[2:])  # the settings of that run
        run_args.out = args.out
        write_outputs(run_args, saved["machine"], saved["rows"], saved["ratios"], saved["notes"], saved["profile"])
        return 0

    warnings.filterwarnings("ignore", message=".*reproducibility.*")
    torch.set_num_threads(1)
    from dexrl.envs import TASKS, make_env

    cores = os.cpu_count() or 1
    gym_id = GYM_IDS[args.task]
    probe = make_env(args.task, num_envs=1)
    obs_dim, act_dim = probe.observation_spec["observation"].shape[-1], probe.action_spec.shape[-1]
    del probe
    net = make_net(obs_dim, act_dim, args.seed)
    np_policy = NumpyPolicy(net)
    info = machine()
    info["loadavg_start"] = os.getloadavg()
    info["command"] = " ".join([".venv/bin/python", "bench/env_throughput.py"] + (argv or sys.argv[1:]))
    rows: list[dict] = []
    notes: list[str] = []
    cases: list[dict] = []  # id, name, num_envs, chunk, close
    probe_speed = SpeedProbe(args.task)

    def add(ident, name, n, chunk, close=None):
        t0 = time.perf_counter()
        warm(chunk, args.warmup)
        cases.append({"id": ident, "name": name, "num_envs": n, "chunk": chunk, "close": close})
        print(f"  built {ident:3s} {name} ({n} envs), warm-up {time.perf_counter() - t0:.1f} s", flush=True)

    print(f"{info['cpu']}, {cores} cores, load {info['loadavg_start']}", flush=True)
    replays = []
    for nb in sorted(set(args.limit_nbatch) | set(args.batch_nbatch)):
        replay = Replay(args.task, nb, net, args.seed)
        replays.append(replay)
        mean, std, mag = replay.action_stats
        notes.append(f"policy actions (nbatch {nb}, {HORIZON} steps): mean {mean:+.3f}, std {std:.3f}, "
                     f"mean |a| {mag:.3f}")
        if "a" not in args.skip and nb in args.limit_nbatch:
            chunk, close, err = rollout_chunk(replay, cores, args.rollout_chunk)
            notes.append(f"(a) nbatch {nb}: the Rollout replay reproduces dexrl's final qpos to {err:.1e}")
            chunking = "" if args.rollout_chunk is None else f", chunk_size={args.rollout_chunk}"
            add("a", f"mujoco.rollout.Rollout(nthread={cores}{chunking}), open-loop replay", nb, chunk, close)
        if "a1" not in args.skip and nb in args.limit_nbatch:
            chunk, close, _ = rollout_chunk(replay, 1, args.rollout_chunk)
            add("a1", "mujoco.rollout.Rollout(nthread=1), open-loop replay", nb, chunk, close)
        if "a'" not in args.skip and nb in args.batch_nbatch:
            chunk, err = batch_chunk(replay)
            notes.append(f"(a') nbatch {nb}: the Batch.step replay reproduces dexrl's final qpos to {err:.1e}")
            add("a'", "dexrl's mujoco.batch.Batch, Python loop of step(nstep=5)", nb, chunk)

    if "b" not in args.skip:
        for n in args.num_envs:
            env = make_env(args.task, num_envs=n, reward="shaped", seed=args.seed)
            chunk, close = sampler_chunk(env, td_policy(net))
            add("b", f"dexrl make_env + EpisodeSampler (torchrl Collector, {n}x{TASKS[args.task].horizon} frames)", n, chunk, close)

    if "c" not in args.skip:
        chunk, close = gym_loop_chunk(gym_id, np_policy, args.seed)
        add("c", f"gymnasium.make('{gym_id}'), Python loop, numpy policy", 1, chunk, close)

    if "d" not in args.skip:
        from torchrl.envs import GymEnv

        gym_make(gym_id)  # registers the ids
        chunk, close = collector_chunk(GymEnv(gym_id), td_policy(net, cast=True), HORIZON)
        add("d", f"torchrl GymEnv('{gym_id}') + Collector (frames_per_batch {HORIZON})", 1, chunk, close)

    if "e" not in args.skip:
        for k in args.async_per_worker:
            chunk, close = async_chunk(gym_id, cores, k, np_policy, args.seed)
            what = "1 env each" if k == 1 else f"SyncVectorEnv of {k} each"
            add("e", f"AsyncVectorEnv, {cores} worker processes x {what}, numpy policy", cores * k, chunk, close)

    # interleaved rounds: every configuration once per round, the order rotated
    # each round, so that the machine's drift falls on all of them alike
    for case in cases:
        case.update(rates=[], foreign_cores=[], probe=[])
    for rnd in range(args.repeats):
        print(f"round {rnd + 1}/{args.repeats}", flush=True)
        shift = rnd % max(len(cases), 1)
        for case in cases[shift:] + cases[:shift]:
            speed = probe_speed()
            rate, foreign = measure_once(case["chunk"], args.seconds, min(args.warmup, 1.0),
                                         args.max_foreign, args.retries, args.max_wait)
            case["rates"].append(rate)
            case["foreign_cores"].append(foreign)
            case["probe"].append(speed)
            print(f"  {case['id']:3s} {case['name']:62s} {case['num_envs']:4d}  {rate:10,.0f} steps/s  "
                  f"other load {foreign:.2f}  probe {speed:,.0f} mj_steps/s", flush=True)
    for case in cases:
        if case["close"] is not None:
            case["close"]()
        rows.append({k: case[k] for k in ("id", "name", "num_envs", "rates", "foreign_cores", "probe")}
                    | {"median": statistics.median(case["rates"])})
    del replays
    probes = [x for r in rows for x in r["probe"]]
    if probes:
        notes.append(f"single-thread speed probe (mj_step, {args.task} model) before each measurement: "
                     f"{min(probes):,.0f} to {max(probes):,.0f} mj_steps/s (max/min {max(probes) / min(probes):.2f}), "
                     f"median {statistics.median(probes):,.0f}")

    info["loadavg_end"] = os.getloadavg()
    order = ["a", "a1", "a'", "b", "c", "d", "e"]
    rows.sort(key=lambda r: order.index(r["id"]))
    limits = [r["median"] for r in rows if r["id"] == "a"]
    limit = max(limits) if limits else max([r["median"] for r in rows], default=1.0)
    rs = ratios(rows)
    md = table(rows, limit)
    print()
    print(md)
    print()
    print(ratio_text(rs))
    for n in notes:
        print(f"note: {n}")
    print(f"load average: start {info['loadavg_start']}, end {info['loadavg_end']}")

    prof_text = None
    if args.profile:
        prof_text = profile_dexrl(args.task, args.profile, net, args.seconds, args.seed)
        print(prof_text)

    write_outputs(args, info, rows, rs, notes, prof_text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
