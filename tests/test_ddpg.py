"""DDPG and DDPGfD: n-step targets, the replay memory, the loss terms, and runs through the Experiment."""

import copy
import json
import logging
import re
from pathlib import Path

import pytest
import torch
from composing import composed
from hydra.errors import ConfigCompositionException
from shared_data import DOOR_DEMOS, needs_shared
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import Actor, ValueOperator
from torchrl.objectives import SoftUpdate

from dexrl.baselines import DDPGfDLoss, ReplayMemory, episode_transitions
from dexrl.baselines.critic import QCritic
from dexrl.baselines.ddpg import exploration
from dexrl.baselines.replay import TorchPrioritizedSampler
from dexrl.baselines.segment_tree import MinTree, SumTree
from dexrl.policy_eval import run_eval
from dexrl.config import DDPGConfig, EvalConfig, TaskConfig
from dexrl.demos import load_demos, save_demos
from dexrl.envs import make_env
from dexrl.experiment import Experiment
from dexrl.experiment.experiment import validate
from dexrl.policies import DeterministicMLP, load_policy, policy_actor
from dexrl.skipped_update import SkippedUpdate

TINY = ["iterations=2", "trajectories_per_iter=4", "num_envs=4", "eval.episodes=2", "eval.every=1", "wandb=false",
        "progress=false", "threads=1", f"demos.path={DOOR_DEMOS}", "algo.hidden_sizes=[16,16]",
        "algo.batch_size=16", "algo.buffer_size=1000", "algo.update_to_data=0.02"]


# ---------------------------------------------------------------- configs


@pytest.mark.parametrize("task", ["relocate", "pen", "door", "hammer"])
@pytest.mark.parametrize("reward", ["shaped", "sparse"])
def test_ddpg_configs_compose_into_typed_objects(task, reward):
    ddpg, ddpgfd = (composed(f"algo={a}", f"task={task}", f"reward={reward}") for a in ("ddpg", "ddpgfd"))
    for cfg in (ddpg, ddpgfd):
        validate(cfg)
        assert isinstance(cfg.algo, DDPGConfig) and cfg.task.name == task
    assert ddpg.algo.name == "ddpg" and not (ddpg.algo.demos_in_buffer or ddpg.algo.prioritized)
    assert (ddpg.algo.nstep_weight, ddpg.algo.actor_l2, ddpg.algo.critic_l2) == (0.0, 0.0, 1e-2)
    a = ddpgfd.algo  # DDPGfD's four parts on DDPG's values
    assert a.name == "ddpgfd" and a.demos_in_buffer and a.prioritized and a.demo_bonus > 0
    assert a.n_step == 10 and a.nstep_weight == 1.0 and a.actor_l2 > 0 and a.critic_l2 > 0
    assert (a.hidden_sizes, a.tau, a.gamma) == (ddpg.algo.hidden_sizes, ddpg.algo.tau, ddpg.algo.gamma)


def test_bad_ddpg_values_are_refused_before_work():
    with pytest.raises(ValueError, match=r"algo.tau must be in \(0, 1\], got 0.0"):
        validate(composed("algo=ddpg", "algo.tau=0"))
    with pytest.raises(ValueError, match="algo.noise must be ou or gaussian, got 'pink'"):
        validate(composed("algo=ddpg", "algo.noise=pink"))
    with pytest.raises(ValueError, match=r"algo.nstep_weight must be >= 0, and 0 unless algo.n_step > 1"):
        validate(composed("algo=ddpgfd", "algo.n_step=1"))
    with pytest.raises(ValueError, match=r"algo.n_step must be >= 1, and 1 unless algo.nstep_weight > 0 .*, got 10"):
        validate(composed("algo=ddpgfd", "algo.nstep_weight=0"))  # else its n-step returns would go unused
    with pytest.raises(ValueError, match="algo.pretrain_steps must be >= 0, and 0 unless algo.demos_in_buffer"):
        validate(composed("algo=ddpg", "algo.pretrain_steps=10"))
    with pytest.raises(ValueError, match="algo.ou_dt must be > 0, got 0.0"):
        validate(composed("algo=ddpg", "algo.ou_dt=0"))
    with pytest.raises(ValueError, match="algo.per_weights must be mean or normalised, got 'sum'"):
        validate(composed("algo=ddpgfd", "algo.per_weights=sum"))
    with pytest.raises(ConfigCompositionException, match="Could not override 'algo.taau'"):
        composed("algo=ddpg", "algo.taau=0.1")


def test_a_non_finite_loss_skips_the_gradient_step_and_changes_nothing():
    from dexrl.baselines.ddpg import DDPGAgent
    from dexrl.collectors import EpisodeSampler

    torch.manual_seed(0)
    env = make_env("door", 2, seed=0, threads=1)
    agent = DDPGAgent(DDPGConfig(hidden_sizes=[8], batch_size=4, update_to_data=0.01), env)
    batch = EpisodeSampler(env, agent.actor, 2).sample()
    batch["next", "reward"][:] = float("nan")  # every transition's TD target is NaN
    before = copy.deepcopy(agent.loss.state_dict())
    with pytest.warns(SkippedUpdate, match=r"4 of 4 DDPG gradient steps skipped \(non-finite loss or gradient\)"):
        metrics = agent.update(batch)
    assert (metrics["ddpg/skipped"], metrics["ddpg/gradient_steps"], agent.gradient_steps) == (4.0, 0.0, 0)
    after = agent.loss.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)  # networks and their targets alike
    assert not agent.actor_optimizer.state and not agent.critic_optimizer.state


@needs_shared
def test_demo_transitions_carry_the_runs_reward_not_the_recorded_one():
    """DDPGfD's demos are replayed with the run's reward: sparse, the goal flag of each replayed step."""
    from dexrl.baselines.demo_episodes import replay_demo_episodes
    from dexrl.demos.replay import replay_actions

    demos = load_demos(DOOR_DEMOS, "door")[11:13]  # demo 11 opens the door for 135 steps, 12 never does
    sparse, shaped = (replay_demo_episodes("door", r, demos, threads=1) for r in ("sparse", "shaped"))
    goal = replay_actions("door", demos, "sparse", threads=1)["next", "goal_achieved"]
    mask = sparse["mask"]
    assert torch.equal(sparse["next", "reward"][mask], goal[mask].float()) and goal[mask].any()
    assert torch.equal(sparse["observation"], shaped["observation"])
    assert not torch.isin(shaped["next", "reward"][mask], torch.tensor([0.0, 1.0])).all()


@needs_shared
def test_ddpgfd_refuses_demos_without_initial_states_before_building_envs(tmp_path, monkeypatch):
    """DDPGfD replays its demos from their recorded initial states: a file without them is refused by name."""
    import dexrl.experiment.experiment as experiment

    demos = [{k: v for k, v in d.items() if k != "init_state_dict"} for d in load_demos(DOOR_DEMOS, "door")[:2]]
    path = save_demos(tmp_path / "stateless.hdf5", demos, "door")
    monkeypatch.setattr(experiment, "make_env", lambda *a, **k: pytest.fail("an env was built"))
    with pytest.raises(ValueError, match=rf"cannot replay demo file {path}: 2 of 2 demos .* "
                                         r"record no whole initial state for door"):
        Experiment(composed("algo=ddpgfd", "reward=sparse", *TINY, f"demos.path={path}"), tmp_path / "run")
    demos = load_demos(DOOR_DEMOS, "door")[:2]
    for demo in demos:  # another model's states
        demo["init_state_dict"]["qpos"] = demo["init_state_dict"]["qpos"][:28]
    path = save_demos(tmp_path / "other-model.hdf5", demos, "door")
    with pytest.raises(ValueError, match=re.escape(f"cannot replay demo file {path}: demo 0's recorded qpos has "
                                                   "shape (28,), door's model has 30 values")):
        Experiment(composed("algo=ddpgfd", "reward=sparse", *TINY, f"demos.path={path}"), tmp_path / "run")


@pytest.mark.parametrize("dt", [0.01, 1.0])
def test_ou_noise_steps_with_its_time_step(dt):
    """x_{t+1} = x_t + θ (0 - x_t) dt + σ √dt N(0, 1), x_0 = 0 at an episode's start: the first two
    steps' noise has std σ √dt and σ √dt √(1 + (1 - θ dt)²); σ 0.2, θ 0.15, 4000 action dims."""
    cfg = DDPGConfig(noise="ou", noise_sigma=0.2, ou_theta=0.15, ou_dt=dt)
    noise = exploration(cfg, 4000)
    torch.manual_seed(0)
    td = TensorDict(action=torch.zeros(1, 4000), step_count=torch.zeros(1, 1, dtype=torch.int64), batch_size=[1])
    with set_exploration_type(ExplorationType.RANDOM):
        first = noise(td.clone())
        again = td.clone().update(first.exclude("action"))
        again["step_count"] += 1
        second = noise(again)
    expected = 0.2 * dt ** 0.5
    assert first["action"].std().item() == pytest.approx(expected, rel=0.05)
    assert second["action"].std().item() == pytest.approx(expected * (1 + (1 - 0.15 * dt) ** 2) ** 0.5, rel=0.05)


# ---------------------------------------------------------------- n-step targets


def test_nstep_targets_match_a_hand_computation():
    """gamma 0.5, n 3. Row 0 terminates at t=3 (t=4, 5 belong to the next episode: masked out);
    row 1 is cut by the time limit at t=5 (truncated: still bootstrapped)."""
    E, T = 2, 6
    reward = torch.tensor([[1.0, 2, 3, 4, 9, 9], [1, 1, 1, 1, 1, 1]]).unsqueeze(-1)
    done = torch.zeros(E, T, 1, dtype=torch.bool)
    done[0, 3] = done[1, 5] = True
    terminated = torch.zeros_like(done)
    terminated[0, 3] = True
    next_obs = (10 * torch.arange(E).unsqueeze(1) + torch.arange(T) + 1).float().unsqueeze(-1)  # s_{t+1}
    episodes = TensorDict(observation=next_obs - 1, action=torch.zeros(E, T, 1),
                          next=TensorDict(observation=next_obs, reward=reward, done=done, terminated=terminated,
                                          batch_size=[E, T]),
                          mask=torch.tensor([[1, 1, 1, 1, 0, 0], [1, 1, 1, 1, 1, 1]], dtype=torch.bool),
                          batch_size=[E, T])
    out = episode_transitions(episodes, gamma=0.5, n_step=3, is_demo=False)
    n = out["nstep"]
    # row 0: 1 + .5*2 + .25*3; 2 + .5*3 + .25*4; 3 + .5*4; 4 -- row 1: 1.75 until the last two steps
    assert n["reward"][:, 0].tolist() == [2.75, 4.5, 5.0, 4.0, 1.75, 1.75, 1.75, 1.75, 1.5, 1.0]
    assert n["steps"][:, 0].tolist() == [3, 3, 2, 1, 3, 3, 3, 3, 2, 1]
    assert n["observation"][:, 0].tolist() == [3, 4, 4, 4, 13, 14, 15, 16, 16, 16]  # s_{t+k}
    # a window that reaches the termination carries it; the time-limit end is not terminal
    assert n["terminated"][:, 0].tolist() == [False, True, True, True] + [False] * 6
    assert n["done"][:, 0].tolist() == [False, True, True, True, False, False, False, True, True, True]
    assert out["next", "reward"][:, 0].tolist() == [1, 2, 3, 4, 1, 1, 1, 1, 1, 1]  # the 1-step ones, unchanged
    assert not out["is_demo"].any() and out.batch_size == (10,)


def constant_critic_loss(q: float, gamma: float, **kw) -> DDPGfDLoss:
    """Actor and critic whose last layers are zero but the critic's bias: Q = q everywhere."""
    actor_net, critic = DeterministicMLP(1, 1, (4,)), QCritic(1, 1, (4,))
    with torch.no_grad():
        for net in (actor_net.net[-1], critic.net[-1]):
            net.weight.zero_()
            net.bias.zero_()
        critic.net[-1].bias.fill_(q)
    return DDPGfDLoss(Actor(actor_net, in_keys=["observation"]),
                      ValueOperator(critic, in_keys=["observation", "action"]), gamma=gamma, **kw)


@pytest.mark.parametrize("weights_mean", [True, False])
def test_loss_targets_weights_and_td_errors_by_hand(weights_mean):
    """Q = 1, gamma 0.5. 1-step targets r + 0.5 (1 - term) Q: [1.5, 2]; n-step R + 0.5^k (1 - term) Q.

    Importance weights [1, 0.5]: Schaul et al.'s mean(w · loss) divides by the batch size, 2;
    torchrl's normalised reduction by Σ w = 1.5.
    """
    loss = constant_critic_loss(1.0, 0.5, nstep_weight=2.0, weights_mean=weights_mean)
    divisor = 2.0 if weights_mean else 1.5
    f, t = False, True
    batch = TensorDict(
        observation=torch.zeros(2, 1), action=torch.zeros(2, 1), priority_weight=torch.tensor([1.0, 0.5]),
        next=TensorDict(observation=torch.zeros(2, 1), reward=torch.tensor([[1.0], [2.0]]),
                        done=torch.tensor([[f], [t]]), terminated=torch.tensor([[f], [t]]), batch_size=[2]),
        nstep=TensorDict(observation=torch.zeros(2, 1), reward=torch.tensor([[3.0], [1.0]]),
                         done=torch.tensor([[f], [f]]), terminated=torch.tensor([[f], [f]]),
                         steps=torch.tensor([[2], [3]]), batch_size=[2]),
        batch_size=[2])
    out = loss(batch)
    assert out["td_error"].tolist() == [0.25, 1.0]  # (1 - 1.5)², (1 - 2)²: the priorities' δ²
    assert out["loss_value"].item() == pytest.approx((1.0 * 0.25 + 0.5 * 1.0) / divisor)
    # n-step targets 3 + 0.25 = 3.25 and 1 + 0.125 = 1.125
    nstep = (1.0 * (1 - 3.25) ** 2 + 0.5 * (1 - 1.125) ** 2) / divisor
    assert out["loss_value_nstep"].item() == pytest.approx(2.0 * nstep)
    assert out["loss_actor"].item() == pytest.approx(-(1.0 + 0.5) / divisor)  # -Q = -1 at each sample


def test_targets_come_from_the_target_networks_which_soft_updates_move_by_tau():
    """Q = 1 online and target; the online critic set to 3: the 1-step target r + 0.5 Q' and the 2-step
    one R + 0.25 Q' still take Q' = 1, until a soft update (tau 0.25) moves Q' to 0.75 + 0.25 x 3 = 1.5."""
    loss = constant_critic_loss(1.0, 0.5, nstep_weight=1.0)
    f = False
    batch = TensorDict(
        observation=torch.zeros(1, 1), action=torch.zeros(1, 1),
        next=TensorDict(observation=torch.zeros(1, 1), reward=torch.tensor([[1.0]]), done=torch.tensor([[f]]),
                        terminated=torch.tensor([[f]]), batch_size=[1]),
        nstep=TensorDict(observation=torch.zeros(1, 1), reward=torch.tensor([[2.0]]), done=torch.tensor([[f]]),
                         terminated=torch.tensor([[f]]), steps=torch.tensor([[2]]), batch_size=[1]),
        batch_size=[1])
    updater = SoftUpdate(loss, tau=0.25)
    online_bias = loss.value_network_params["module", "net", "2", "bias"]
    with torch.no_grad():
        online_bias.fill_(3.0)
    out = loss(batch)
    assert out["td_error"].item() == pytest.approx((3 - 1.5) ** 2)
    assert out["loss_value_nstep"].item() == pytest.approx((3 - 2.25) ** 2)
    updater.step()
    assert loss.target_value_network_params["module", "net", "2", "bias"].item() == pytest.approx(1.5)
    out = loss(batch)
    assert out["td_error"].item() == pytest.approx((3 - 1.75) ** 2)
    assert out["loss_value_nstep"].item() == pytest.approx((3 - 2.375) ** 2)


def test_each_loss_term_sends_gradients_only_to_its_own_network():
    torch.manual_seed(0)
    actor_net, critic = DeterministicMLP(3, 2, (8,)), QCritic(3, 2, (8,))
    loss = DDPGfDLoss(Actor(actor_net, in_keys=["observation"]),
                      ValueOperator(critic, in_keys=["observation", "action"]), gamma=0.9, nstep_weight=1.0,
                      actor_l2=0.1, critic_l2=0.1)
    nxt = TensorDict(observation=torch.randn(5, 3), reward=torch.randn(5, 1), done=torch.zeros(5, 1, dtype=bool),
                     terminated=torch.zeros(5, 1, dtype=bool), batch_size=[5])
    batch = TensorDict(observation=torch.randn(5, 3), action=torch.rand(5, 2) * 2 - 1, next=nxt,
                       nstep=nxt.clone().set("steps", torch.full((5, 1), 3)), batch_size=[5])
    owner = {"loss_actor": "actor", "loss_l2_actor": "actor", "loss_value": "critic", "loss_value_nstep": "critic",
             "loss_l2_value": "critic"}
    for term, net in owner.items():
        for p in loss.parameters():
            p.grad = None
        loss(batch.clone())[term].backward()
        touched = {name for name, module in (("actor", actor_net), ("critic", critic))
                   if any(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())}
        assert touched == {net}, term
        targets = [p for k, p in loss.named_parameters() if k.startswith("target_")]
        assert all(p.grad is None for p in targets), term


def test_the_l2_terms_are_half_the_weight_times_the_squared_weights_and_leave_the_biases_alone():
    torch.manual_seed(0)
    actor_net, critic = DeterministicMLP(3, 2, (8,)), QCritic(3, 2, (8,))

    def l2_terms(**kw):
        loss = DDPGfDLoss(Actor(actor_net, in_keys=["observation"]),
                          ValueOperator(critic, in_keys=["observation", "action"]), gamma=0.9, actor_l2=0.1,
                          critic_l2=0.3, **kw)
        obs = torch.randn(4, 3)
        nxt = TensorDict(observation=obs, reward=torch.zeros(4, 1), done=torch.zeros(4, 1, dtype=bool),
                         terminated=torch.zeros(4, 1, dtype=bool), batch_size=[4])
        out = loss(TensorDict(observation=obs, action=torch.zeros(4, 2), next=nxt, batch_size=[4]))
        return out["loss_l2_actor"], out["loss_l2_value"]

    def squares(net, biases):
        return sum(float(p.detach().pow(2).sum()) for name, p in net.named_parameters()
                   if biases or name.endswith("weight"))

    actor_term, critic_term = l2_terms()
    assert actor_term.item() == pytest.approx(0.1 / 2 * squares(actor_net, biases=False), rel=1e-6)
    assert critic_term.item() == pytest.approx(0.3 / 2 * squares(critic, biases=False), rel=1e-6)
    (actor_term + critic_term).backward()
    for net in (actor_net, critic):
        for name, p in net.named_parameters():
            expected = 0.1 if net is actor_net else 0.3
            if name.endswith("weight"):
                assert torch.allclose(p.grad, expected * p.detach()), name
            else:
                assert p.grad is None, name
    actor_term, critic_term = l2_terms(l2_biases=True)
    assert actor_term.item() == pytest.approx(0.1 / 2 * squares(actor_net, biases=True), rel=1e-6)
    assert critic_term.item() == pytest.approx(0.3 / 2 * squares(critic, biases=True), rel=1e-6)
    assert squares(critic, biases=True) > squares(critic, biases=False)


# ---------------------------------------------------------------- replay memory


def transitions(values, is_demo: bool) -> TensorDict:
    v = torch.as_tensor(values, dtype=torch.float32).unsqueeze(-1)
    return TensorDict(observation=v, action=v, is_demo=torch.full((len(v),), is_demo), batch_size=[len(v)])


def test_segment_trees_sum_min_and_search():
    s, m = SumTree(5), MinTree(5)
    s[[0, 1, 2, 3, 4]] = torch.tensor([1.0, 2, 0, 3, 4])
    m[[0, 1, 3]] = torch.tensor([5.0, 2, 7])
    assert (s.query(0, 5), s.query(1, 4), m.query(0, 5), m.query(2, 3)) == (10.0, 5.0, 2.0, float("inf"))
    # cumulative sums 1, 3, 3, 6, 10: the first leaf whose running sum exceeds each mass (zero leaves never)
    assert s.scan_lower_bound([0.0, 0.99, 1.0, 2.9, 3.0, 5.5, 6.0, 9.99]).tolist() == [0, 0, 1, 1, 3, 3, 4, 4]
    s[[1, 1]] = torch.tensor([10.0, 0.5])  # a repeated index keeps the last value
    assert s.query(0, 5) == 8.5


def test_demo_transitions_survive_a_full_buffer():
    memory = ReplayMemory(capacity=5, batch_size=4, demos=transitions([100, 101, 102], True))
    memory.extend(transitions(range(4), False))
    memory.extend(transitions(range(4, 8), False))
    stored = memory.buffer.storage[: len(memory)]
    assert len(memory) == 8 and memory.demos == 3
    # slots 0-2: the demos; slots 3-7: a ring over the agent's transitions (4 went to slot 7, 5-7 over 0-2)
    assert stored["observation"][:, 0].tolist() == [100, 101, 102, 5, 6, 7, 3, 4]
    assert stored["is_demo"].tolist() == [True] * 3 + [False] * 5
    memory.extend(transitions(range(8, 20), False))  # more than the ring at once: the newest 5, from slot 6 on
    assert memory.buffer.storage[: len(memory)]["observation"][:, 0].tolist() == [100, 101, 102, 17, 18, 19, 15, 16]
    for k in (20, 21, 22):  # torchrl's one-at-a-time add keeps to the ring too
        memory.buffer.add(transitions([k], False)[0])
    assert memory.buffer.storage[: len(memory)]["observation"][:, 0].tolist() == [100, 101, 102, 22, 18, 19, 20, 21]


def test_priorities_come_from_td_errors_and_demos_keep_their_bonus():
    alpha, beta, eps, bonus = 0.5, 1.0, 0.01, 0.5
    memory = ReplayMemory(capacity=4, batch_size=2, demos=transitions([100, 101], True), prioritized=True,
                          alpha=alpha, beta=beta, eps=eps, demo_bonus=bonus)
    memory.extend(transitions([0, 1, 2], False))
    batch = memory.buffer.storage[torch.tensor([0, 1, 2, 3, 4])]
    memory.update_priority(batch, torch.tensor([0.2, 0.0, 0.3, 0.7, 0.0]))
    tree = memory.buffer.sampler._sum_tree
    expected = [(0.2 + bonus + eps) ** alpha, (0.0 + bonus + eps) ** alpha, (0.3 + eps) ** alpha,
                (0.7 + eps) ** alpha, (0.0 + eps) ** alpha]
    assert tree[torch.arange(5)].tolist() == pytest.approx(expected, rel=1e-6)
    sample = memory.sample()
    # importance weights (p_i / p_min)^-beta, p_min the smallest (here that of slot 4)
    weights = [(expected[i] / expected[4]) ** -beta for i in sample["index"].tolist()]
    assert sample["priority_weight"].tolist() == pytest.approx(weights, rel=1e-6)
    assert sample["is_demo"].tolist() == [i < 2 for i in sample["index"].tolist()]


def test_every_low_priority_transition_can_be_drawn():
    """The point on the priority mass is drawn finer than float32's 2^-24 of the total: 2^16 transitions of
    priority 2^-28 each (the total 1, with one of 1 - 2^-12) lie 16 to a float32 step, so only every 16th
    could be drawn; in 2^20 draws about 256 land on them, in every one of the 16 positions within a step."""
    light = 2 ** 16
    torch.manual_seed(0)  # the memory's generator is drawn from torch's
    memory = ReplayMemory(capacity=light + 1, batch_size=2 ** 20, prioritized=True, alpha=1.0, beta=0.5, eps=0.0)
    memory.extend(transitions(range(light + 1), False))
    memory.buffer.update_priority(torch.arange(light + 1), torch.tensor([2.0 ** -28] * light + [1 - 2.0 ** -12]))
    drawn = memory.sample()["index"]
    lights = drawn[drawn < light]
    assert 150 < len(lights) < 400  # 2^20 x 2^-12 = 256 expected
    assert sorted(set((lights % 16).tolist())) == list(range(16))


def test_prioritized_memory_does_not_warn_of_torchrl_trees_it_does_not_use():
    """torchrl warns at every PrioritizedSampler when its compiled trees fail to load, as they do here."""
    from torchrl._extension import EXTENSION_WARNING
    from torchrl.data import PrioritizedSampler
    from torchrl.data.replay_buffers.samplers import prioritized

    messages = []
    handler = logging.Handler()
    handler.emit = lambda record: messages.append(record.getMessage())
    torchrl_log = logging.getLogger("torchrl")
    torchrl_log.addHandler(handler)
    try:
        ReplayMemory(capacity=4, batch_size=2, demos=transitions([100, 101], True), prioritized=True)
        ours = list(messages)
        if prioritized.SumSegmentTreeFp32 is None:  # torchrl does warn here, on the same trees unfiltered
            type("Unfiltered", (PrioritizedSampler,), {"_init": TorchPrioritizedSampler._init})(4, 0.5, 1.0)
            assert messages[len(ours):] == [EXTENSION_WARNING]
    finally:
        torchrl_log.removeHandler(handler)
    assert EXTENSION_WARNING not in ours


def test_memory_state_round_trips_exactly():
    def filled():
        torch.manual_seed(3)
        m = ReplayMemory(capacity=6, batch_size=3, demos=transitions([100, 101], True), prioritized=True)
        m.extend(transitions(range(9), False))
        return m

    a = filled()
    a.update_priority(a.sample(), torch.tensor([0.5, 1.0, 2.0]))
    state = a.state_dict()
    torch.manual_seed(4)
    b = ReplayMemory(capacity=6, batch_size=3, demos=transitions([100, 101], True), prioritized=True)  # as resumed
    b.load_state_dict(state)
    assert len(b) == len(a)
    for _ in range(3):
        sa, sb = a.sample(), b.sample()
        assert torch.equal(sa["index"], sb["index"]) and torch.equal(sa["priority_weight"], sb["priority_weight"])
    assert torch.equal(a.buffer.storage[:8]["observation"], b.buffer.storage[:8]["observation"])
    a.extend(transitions([50], False))
    b.extend(transitions([50], False))
    assert torch.equal(a.buffer.storage[:8]["observation"], b.buffer.storage[:8]["observation"])
    half = ReplayMemory(capacity=100, batch_size=3)
    half.extend(transitions(range(5), False))
    assert half.state_dict()["data"]["observation"].untyped_storage().nbytes() == 5 * 4  # not the 100 slots


@pytest.mark.parametrize("prioritized", [False, True])
def test_a_partly_filled_memory_with_demos_resumes_at_its_size(prioritized):
    """The resumed memory wrote the demos when it was made: loading must not count them twice (a uniform
    draw from 13 slots of 7 filled ones read empty slots, whose zeros made every loss non-finite)."""
    def made():
        return ReplayMemory(capacity=20, batch_size=64, demos=transitions([100, 101], True), prioritized=prioritized)

    torch.manual_seed(3)
    a = made()
    a.extend(transitions(range(5), False))
    state = a.state_dict()
    b = made()
    b.load_state_dict(state)
    assert len(b) == len(a) == 7
    sa, sb = a.sample(), b.sample()
    assert torch.equal(sa["index"], sb["index"]) and int(sb["index"].max()) < 7
    assert torch.equal(sa["observation"], sb["observation"])


# ---------------------------------------------------------------- runs


def metrics(run: Path) -> dict:
    scalars = run / "metrics" / "scalars"
    return {p.relative_to(scalars).as_posix(): p.read_text() for p in sorted(scalars.rglob("*.csv"))
            if p.parent.name != "time"}


@needs_shared
@pytest.mark.parametrize("algo,reward", [("ddpg", "shaped"), ("ddpgfd", "sparse")])
def test_two_iterations_end_to_end_and_the_policy_evaluates(tmp_path, algo, reward):
    run = tmp_path / algo
    extra = ["algo.pretrain_steps=5"] if algo == "ddpgfd" else []
    summary = Experiment(composed(f"algo={algo}", f"reward={reward}", *TINY, *extra), run).run()
    assert json.loads((run / "summary.json").read_text()) == summary
    assert summary["env_steps"] == 2 * 4 * 200 and summary["iterations"] == 2
    scalars = run / "metrics" / "scalars"
    steps = [float(r.split(",")[1]) for r in (scalars / "ddpg" / "gradient_steps.csv").read_text().split()]
    assert steps == [16.0, 16.0]  # 0.02 gradient steps per env step: 800 * 0.02 per iteration
    buffer = [float(r.split(",")[1]) for r in (scalars / "ddpg" / "buffer_size.csv").read_text().split()]
    if algo == "ddpgfd":  # the 25 replayed demos (6729 steps) stay; the 1000 agent slots fill, then cycle
        assert buffer == [6729 + 800, 6729 + 1000]
        assert (scalars / "pretrain" / "gradient_steps.csv").read_text().strip() == "0,5.0"
    else:
        assert buffer == [800, 1000]
    assert (scalars / "eval" / "success_rate.csv").read_text().count("\n") == 3
    net = load_policy(run / "policy.pt", 39, 28)
    assert isinstance(net, DeterministicMLP) and net.hidden_sizes == (16, 16)
    from_folder = load_policy(run, 39, 28)  # a run folder stands for its policy.pt
    assert all(torch.equal(a, b) for a, b in zip(from_folder.state_dict().values(), net.state_dict().values()))
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="is a folder without policy.pt or checkpoints/iter_"):
        load_policy(tmp_path / "empty", 39, 28)
    result = run_eval(EvalConfig(task=TaskConfig("door"), policy=str(run), episodes=2, threads=1), tmp_path / "eval")
    episodes = result["per_episode"]
    assert result["episodes"] == len(episodes) == 2 and all(e["length"] == 200 for e in episodes)
    assert result["success_rate"] == sum(e["success"] for e in episodes) / 2
    # what fixes the episodes, and which file the run folder stood for, are in episodes.json
    saved = json.loads((tmp_path / "eval" / "episodes.json").read_text())
    assert (saved["policy"], saved["policy_file"]) == (str(run), str(run / "policy.pt"))
    assert (saved["seed"], saved["num_envs"], saved["stochastic"]) == (0, 2, False)


def test_collection_and_learning_alternate_round_by_round(tmp_path):
    """Four episodes per iteration in rounds of two: the second round is collected by the actor that
    learnt from the first (no noise, so the sampled actions are the actor's own)."""
    cfg = composed("algo=ddpg", "reward=shaped", *TINY, "num_envs=2", "iterations=1", "algo.noise=gaussian",
                   "algo.noise_sigma=0.0")
    experiment = Experiment(cfg, tmp_path / "run")
    agent, seen = experiment.agent, []
    learn = agent.observe

    def observe(episodes):
        before = copy.deepcopy(agent.policy)
        learn(episodes)
        seen.append((episodes.clone(), before, copy.deepcopy(agent.policy), len(agent.memory)))

    agent.observe = observe
    summary = experiment.run()
    assert len(seen) == 2 and [size for *_, size in seen] == [400, 800]
    (first, untrained, after_first, _), (second, before_second, _, _) = seen
    # the collector ran the actor on one step's observations at a time, this on whole episodes: on some
    # CPUs (AMD EPYC, torch 2.13) a matmul's float rounding depends on its batch's shape
    same = dict(rtol=1e-5, atol=1e-7)
    with torch.no_grad():
        torch.testing.assert_close(first["action"], untrained(first["observation"]), **same)
        # round two's actions are those of the actor that learnt from round one
        torch.testing.assert_close(second["action"], after_first(second["observation"]), **same)
        # and not the untrained actor's: 16 gradient steps moved its actions by about 2e-3 (of at most 6e-3)
        assert (second["action"] - untrained(second["observation"])).abs().max() > 1e-4
    assert all(torch.equal(a, b) for a, b in zip(before_second.parameters(), after_first.parameters()))
    steps = (tmp_path / "run" / "metrics" / "scalars" / "ddpg" / "gradient_steps.csv").read_text()
    assert steps.strip() == "1,16.0" and summary["env_steps"] == 800  # 8 after each round of 400 transitions


@needs_shared
@pytest.mark.parametrize("algo,reward", [("ddpg", "shaped"), ("ddpgfd", "sparse")])
def test_resume_equals_an_uninterrupted_run(tmp_path, algo, reward):
    """A run stopped after its iteration-2 checkpoint and resumed to 3 ends as one run straight to 3, the
    fraction of a gradient step owed at the cut included (0.0173 per env step: 13.84 per iteration), with
    a memory that never fills (the demos and 2400 transitions in 9000 slots): its size is logged too."""
    tiny = [a for a in TINY if not a.startswith(("algo.buffer_size=", "algo.update_to_data="))]
    args = [f"algo={algo}", f"reward={reward}", *tiny, "checkpoint_every=1", "algo.noise=ou",
            "algo.update_to_data=0.0173", "algo.buffer_size=9000"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    Experiment(composed(*args, "iterations=3"), whole).run()
    Experiment(composed(*args, "iterations=2"), cut).run()
    Experiment(composed(*args, "iterations=3", "resume=true"), cut).run()
    assert metrics(cut) == metrics(whole)
    steps = (cut / "metrics" / "scalars" / "ddpg" / "gradient_steps.csv").read_text().split()
    assert [float(r.split(",")[1]) for r in steps] == [13.0, 14.0, 14.0]  # 13.84, 0.84 + 13.84, 0.68 + 13.84
    a, b = (torch.load(r / "policy.pt", weights_only=True)["state_dict"] for r in (whole, cut))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_a_run_saved_before_l2_biases_existed_resumes_only_as_it_ran(tmp_path):
    """Such a run's L2 terms took the biases too: it goes on so with algo.l2_biases=true, and is refused without."""
    from dexrl.experiment.experiment import RunRefused

    run = tmp_path / "run"
    Experiment(composed("algo=ddpg", *TINY, "iterations=1", "algo.l2_biases=true"), run).run()
    saved = json.loads((run / "config.json").read_text())
    del saved["algo"]["l2_biases"]  # as dexrl wrote it before the setting existed
    (run / "config.json").write_text(json.dumps(saved))
    with pytest.raises(RunRefused, match=r"differs from the saved one in: algo.l2_biases "):
        Experiment(composed("algo=ddpg", *TINY, "resume=true"), run)
    resumed = Experiment(composed("algo=ddpg", *TINY, "algo.l2_biases=true", "resume=true"), run).run()
    assert resumed["iterations"] == 2


def test_deterministic_actor_ignores_exploration_and_has_a_policy_file(tmp_path):
    net = DeterministicMLP(4, 2, (8,))
    from dexrl.policies import save_policy
    save_policy(net, tmp_path / "p.pt")
    loaded = load_policy(tmp_path / "p.pt", 4, 2)
    obs = torch.randn(3, 4)
    assert torch.equal(loaded(obs), net(obs)) and loaded(obs).abs().max() <= 1
    for mode in (ExplorationType.DETERMINISTIC, ExplorationType.RANDOM):  # RANDOM: dexrl-eval stochastic=true
        with set_exploration_type(mode):
            td = policy_actor(loaded)(TensorDict(observation=obs, batch_size=[3]))
        assert torch.equal(td["action"], net(obs)), mode
    with pytest.raises(ValueError, match="outputs actions of size 2, the task expects 28"):
        load_policy(tmp_path / "p.pt", 4, 28)
