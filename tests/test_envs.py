"""The batched ADROIT env: specs, fidelity to Gymnasium-Robotics v1, resets, bad input."""

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from shared_data import expert, needs_shared

from dexrl.envs import TASKS, make_env
from dexrl.envs.model import asset_dir
from dexrl.envs.rotations import quat2euler, quat2mat
from dexrl.policies import load_policy

gym.register_envs(gymnasium_robotics)
V1 = {"door": "AdroitHandDoor-v1", "hammer": "AdroitHandHammer-v1", "pen": "AdroitHandPen-v1",
      "relocate": "AdroitHandRelocate-v1"}
# v1's shaped reward for door, hammer and relocate starts with +0.1|palm - object|; the paper's with -0.1
V1_SIGN_DEFECT = {"door": ("S_grasp", "S_handle"), "hammer": ("S_grasp", "Object"), "relocate": ("S_grasp", "Object")}


def random_actions(env, steps, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand((steps, *env.action_spec.shape), generator=g) * 2 - 1


def v1_paper_reward(task, g, reward):
    """v1's dense reward with its sign defect undone: the paper's shaped reward."""
    if task in V1_SIGN_DEFECT:
        site, body = V1_SIGN_DEFECT[task]
        names = g._model_names
        palm = g.data.site_xpos[names.site_name2id[site]]
        other = (g.data.site_xpos[names.site_name2id[body]] if body.startswith("S_")
                 else g.data.xpos[names.body_name2id[body]])
        reward -= 0.2 * np.linalg.norm(palm - other)
    return reward


def drive(env, actions):
    """Step through the given actions (partial resets included); stack the outputs."""
    td, outs = env.reset(), []
    for a in actions:
        td["action"] = a
        out, td = env.step_and_maybe_reset(td)
        outs.append(out["next"].clone())
    return torch.stack(outs, 1)


@pytest.mark.parametrize("task", list(TASKS))
@pytest.mark.parametrize("reward", ["shaped", "sparse"])
def test_specs(task, reward):
    env = make_env(task, num_envs=3, reward=reward, seed=0)
    check_env_specs(env)
    assert env.observation_spec["observation"].shape == (3, TASKS[task].obs_dim)
    assert env.action_spec.shape == (3, TASKS[task].act_dim)


@pytest.mark.parametrize("task", list(TASKS))
def test_matches_gymnasium_v1_from_the_same_state(task):
    """Same simulator state and actions: the same observations, and the paper's rewards."""
    g = gym.make(V1[task]).unwrapped
    g_sparse = gym.make(V1[task], reward_type="sparse").unwrapped
    obs, _ = g.reset(seed=3)
    g_sparse.reset(seed=3)
    state = g.get_env_state()
    env = make_env(task, num_envs=1, seed=0)
    env.reset()
    td = env.reset_to_state(**state)  # v1's whole state, the keys it does not read back included
    np.testing.assert_allclose(td["observation"][0].numpy(), obs, atol=1e-6, rtol=1e-6)
    for a in random_actions(env, 60, seed=1)[:, 0].double().numpy():
        obs, reward, *_ = g.step(a)
        _, sparse, *_ = g_sparse.step(a)
        td = env.step(td.set("action", torch.tensor(a[None], dtype=torch.float32)))["next"]
        np.testing.assert_allclose(td["observation"][0].numpy(), obs, atol=1e-5, rtol=1e-5)
        assert td["reward"].item() == pytest.approx(v1_paper_reward(task, g, reward), rel=1e-5, abs=1e-5)
        assert td["goal_achieved"].item() == (sparse == 10.0)


# the largest bonus of each task's shaped reward (ADROIT.md): no step earns more than it without it
TOP_BONUS = {"door": 10.0, "hammer": 75.0, "pen": 50.0, "relocate": 20.0}


@needs_shared
@pytest.mark.parametrize("task", list(TASKS))
def test_goal_flags_and_bonuses_match_gymnasium_v1_along_an_experts_episode(task):
    """Random actions never reach a goal nor earn a bonus; the released expert does, so its episode compares
    the per-step goal flag, the sparse reward and the shaped reward's bonuses with v1's where they hold."""
    g = gym.make(V1[task]).unwrapped
    g_sparse = gym.make(V1[task], reward_type="sparse").unwrapped
    g.reset(seed=0)  # a start from which the expert reaches the goal on every task (pen's: on half of v1's seeds)
    g_sparse.reset(seed=0)
    shaped = make_env(task, num_envs=1, reward="shaped", seed=0, threads=1)
    env = make_env(task, num_envs=1, reward="sparse", seed=0, threads=1)
    shaped.reset(), env.reset()
    td, td_shaped = env.reset_to_state(**g.get_env_state()), shaped.reset_to_state(**g.get_env_state())
    net = load_policy(expert(task), env.task.obs_dim, env.task.act_dim)
    flags, rewards = [], []
    for _ in range(env.horizon):
        with torch.no_grad():
            action = net(td["observation"])[0].clamp(-1, 1)
        _, reward, terminated, *_ = g.step(action[0].double().numpy())
        _, sparse, *_ = g_sparse.step(action[0].double().numpy())
        td = env.step(td.set("action", action))["next"]
        td_shaped = shaped.step(td_shaped.set("action", action))["next"]
        flags.append(td["goal_achieved"].item())
        assert flags[-1] == (sparse == 10.0) and td["reward"].item() == float(flags[-1])
        rewards.append(td_shaped["reward"].item())
        assert rewards[-1] == pytest.approx(v1_paper_reward(task, g, reward), rel=1e-5, abs=1e-5)
        if terminated:
            break
    assert any(flags) and not all(flags)  # the comparison saw both values
    assert max(rewards) > TOP_BONUS[task]  # and the largest bonus (so the smaller ones too)


def test_sparse_reward_is_goal_indicator_and_success_counts_goal_steps():
    env = make_env("door", num_envs=3, reward="sparse", seed=0)
    env.reset()
    # recorded states with the door wide open (the goal holds at every step), closed, and just short of 1.35
    model = env.batch.model
    qpos = np.zeros((3, model.nq))
    qpos[:, env.task.hinge] = [1.5, 0.0, 1.3]
    td = env.reset_to_state(qpos, np.zeros((3, model.nv)), door_body_pos=np.tile(model.body("frame").pos, (3, 1)))
    for k in range(1, 28):
        td = env.step(td.set("action", torch.zeros(3, 28)))["next"]
        hinge = env._sim.qpos[:, env.task.hinge]
        assert td["reward"][:, 0].tolist() == [float(h >= 1.35) for h in hinge] == [1.0, 0.0, 0.0]
        assert td["goal_steps"][:, 0].tolist() == [k, 0, 0]
        assert td["success"][:, 0].tolist() == [k > 25, False, False]  # more than 25 goal steps


def test_success_thresholds_are_the_specs():
    """../shared/spec/ADROIT.md: success is the goal held for more than 25 steps (pen: 20); the step at
    which door's count passes 25 is checked above."""
    assert {t: c.success_steps for t, c in TASKS.items()} == {"relocate": 25, "pen": 20, "door": 25, "hammer": 25}


def test_same_seed_same_trajectories_other_seed_differs():
    a = drive(make_env("relocate", 4, seed=7), random_actions(make_env("relocate", 4), 30))
    b = drive(make_env("relocate", 4, seed=7), random_actions(make_env("relocate", 4), 30))
    c = drive(make_env("relocate", 4, seed=8), random_actions(make_env("relocate", 4), 30))
    assert torch.equal(a["observation"], b["observation"]) and torch.equal(a["reward"], b["reward"])
    assert not torch.equal(a["observation"][:, 0], c["observation"][:, 0])
    # each simulation has its own randomisation: their first observations differ before any action
    first = make_env("relocate", 4, seed=7).reset()["observation"]
    assert all(not torch.equal(first[i], first[j]) for i in range(4) for j in range(i))


def test_episodes_do_not_depend_on_num_envs():
    """Simulation i's episodes are fixed by the seed and i, not by how many simulations run beside it."""
    actions = random_actions(make_env("door", 3), 210)  # past the horizon: the partial reset's draw too
    two = drive(make_env("door", 2, seed=5, threads=1), actions[:, :2])
    three = drive(make_env("door", 3, seed=5, threads=1), actions)
    assert torch.equal(two["observation"], three["observation"][:2])
    fresh = make_env("door", 3, seed=5, threads=1).reset()["observation"]
    assert not torch.equal(fresh[2], fresh[1])  # the third simulation draws its own door, not a copy


@pytest.mark.parametrize("task,horizon", [("relocate", 200), ("door", 200), ("hammer", 200), ("pen", 100)])
def test_an_episode_without_termination_lasts_the_papers_horizon(task, horizon):
    env = make_env(task, num_envs=2, seed=0, threads=1)
    out = drive(env, torch.zeros(horizon + 3, *env.action_spec.shape))
    done, truncated, terminated = (out[key][..., 0] for key in ("done", "truncated", "terminated"))
    assert not terminated[:, :horizon].any()  # zero actions drop no pen
    for i in range(2):
        assert torch.nonzero(done[i]).flatten().tolist()[0] == horizon - 1
        assert truncated[i, horizon - 1] and not done[i, : horizon - 1].any()
        assert out["step_count"][i, horizon - 1, 0] == horizon


def test_episodes_do_not_depend_on_threads():
    """Simulation i's episodes are fixed by the seed, whatever the number of MuJoCo threads."""
    actions = random_actions(make_env("hammer", 2), 20)
    two = drive(make_env("hammer", 2, seed=5, threads=1), actions)
    also = drive(make_env("hammer", 2, seed=5, threads=2), actions)
    assert torch.equal(two["observation"], also["observation"])


def test_the_samplers_first_episodes_start_where_a_fresh_envs_reset_does():
    """The Collector resets the env when it is built; the sampler's first batch must not skip that draw,
    so that a video of the evaluation's first episodes (a plain reset) films the episodes it scored."""
    from dexrl.collectors import EpisodeSampler
    from dexrl.policies import GaussianMLP, make_actor

    env = make_env("door", 3, seed=7, threads=1)
    batch = EpisodeSampler(env, make_actor(GaussianMLP(env.task.obs_dim, env.task.act_dim)), 3).sample()
    fresh = make_env("door", 3, seed=7, threads=1).reset()
    torch.testing.assert_close(batch["observation"][:, 0], fresh["observation"], rtol=0, atol=0)


def test_a_calls_later_rounds_start_the_same_episodes_whatever_the_policy():
    """Pen, 4 simulations, 12 episodes in 3 rounds: a noisy policy drops the pen twice in some rounds (one
    more reset each), a calm one never does; the episodes start alike all the same."""
    from torchrl.envs.utils import ExplorationType

    from dexrl.collectors import EpisodeSampler
    from dexrl.policies import GaussianMLP, make_actor

    def sampled(exploration):
        torch.manual_seed(0)
        env = make_env("pen", 4, seed=3, threads=1)
        actor = make_actor(GaussianMLP(env.task.obs_dim, env.task.act_dim))
        return EpisodeSampler(env, actor, 12, exploration=exploration).sample()

    noisy, calm = sampled(ExplorationType.RANDOM), sampled(ExplorationType.DETERMINISTIC)
    ends = lambda b: b["next", "done"][..., 0].sum(1)  # noqa: E731  # ends per row, masked successors' too
    assert (ends(noisy) == 2).any() and (ends(calm) == 1).all()
    torch.testing.assert_close(noisy["observation"][:, 0], calm["observation"][:, 0], rtol=0, atol=0)


def test_an_evaluations_episodes_do_not_follow_from_the_policy_evaluated_before():
    """A training run evaluates every few iterations on one env: after a noisy policy that drops the pen
    (one more reset each time) or a calm one that never does, the next evaluation starts the same episodes;
    and where no episode ends early the generators end where the rounds themselves leave them."""
    from torchrl.envs.utils import ExplorationType

    from dexrl.collectors import EpisodeSampler
    from dexrl.evaluation import evaluate
    from dexrl.policies import GaussianMLP, make_actor

    def second_evaluation(first_stochastic):
        torch.manual_seed(0)
        env = make_env("pen", 4, seed=3, threads=1)
        actor = make_actor(GaussianMLP(env.task.obs_dim, env.task.act_dim))
        first = evaluate(env, actor, 4, stochastic=first_stochastic)
        start = env.reset()["observation"]  # (a reset draws as the next evaluation's first does)
        return first, start

    (noisy, after_noisy), (calm, after_calm) = second_evaluation(True), second_evaluation(False)
    assert (noisy.lengths < 100).any() and (calm.lengths == 100).all()  # the noisy one dropped pens
    torch.testing.assert_close(after_noisy, after_calm, rtol=0, atol=0)
    door, rounds = make_env("door", 3, seed=7, threads=1), make_env("door", 3, seed=7, threads=1)
    actor = make_actor(GaussianMLP(door.task.obs_dim, door.task.act_dim))
    evaluate(door, actor, 6)
    sampler = EpisodeSampler(rounds, actor, 6, exploration=ExplorationType.DETERMINISTIC)
    sampler.sample()
    sampler.shutdown()
    assert door.rng_state() == rounds.rng_state()  # door ends no episode early: the rule changes nothing


def test_an_episode_that_ends_early_is_scored_up_to_its_end_only():
    """Row 0 ends at step 2 (a dropped pen) and its masked successor at 4; row 1 runs to the horizon."""
    from tensordict import TensorDict

    from dexrl.collectors import episode_stats, first_episode_mask

    col = lambda rows, dtype=torch.float32: torch.tensor(rows, dtype=dtype)[..., None]  # noqa: E731
    done = col([[0, 1, 0, 1], [0, 0, 0, 1]], torch.bool)
    nxt = TensorDict(done=done, reward=col([[1.0, 2.0, 10.0, 20.0], [1.0, 1.0, 1.0, 1.0]]),
                     success=col([[0, 1, 0, 0], [0, 0, 1, 1]], torch.bool),
                     goal_steps=col([[0, 1, 0, 0], [0, 0, 1, 2]], torch.int64), batch_size=[2, 4])
    batch = TensorDict(next=nxt, batch_size=[2, 4])
    batch["mask"] = first_episode_mask(done[..., 0])
    assert batch["mask"].tolist() == [[True, True, False, False], [True] * 4]
    stats = episode_stats(batch)
    assert stats.returns.tolist() == [3.0, 4.0] and stats.lengths.tolist() == [2, 4]
    assert stats.success.tolist() == [True, True] and stats.goal_steps.tolist() == [1, 2]
    assert stats.success_rate == 1.0 and stats.mean_return == 3.5


def test_a_last_round_with_fewer_episodes_than_simulations_keeps_only_those():
    from dexrl.collectors import EpisodeSampler
    from dexrl.policies import GaussianMLP, make_actor

    env = make_env("door", 4, seed=1, threads=1)
    sampler = EpisodeSampler(env, make_actor(GaussianMLP(env.task.obs_dim, env.task.act_dim)), 5)
    batch = sampler.sample()
    assert batch.batch_size == torch.Size([5, 200]) and sampler.env_steps_per_call == 2 * 4 * 200
    fresh = make_env("door", 4, seed=1, threads=1)
    fresh.reset()
    fresh.skip_reset_draws(1)  # round 2 starts two reset draws on: the first round's start and end
    second = fresh.reset()
    torch.testing.assert_close(batch["observation"][4, 0], second["observation"][0], rtol=0, atol=0)


def test_partial_reset_keeps_the_others_running():
    env = make_env("pen", num_envs=4, seed=0)
    out = drive(env, random_actions(env, 230, seed=2))
    steps, done = out["step_count"][..., 0], out["done"][..., 0]
    assert done.any(1).all()  # every simulation finished at least one episode
    first_done = done.float().argmax(1)
    assert len(set(first_done.tolist())) > 1  # pen drops end episodes at different times
    for i in range(4):
        ends = torch.nonzero(done[i]).flatten().tolist()
        # the count restarts after each end, without touching the other simulations
        for e in ends:
            if e + 1 < steps.shape[1]:
                assert steps[i, e + 1] == 1
        assert (steps[i] <= 100).all()
    # each episode counts its steps from 1; without a drop it lasts exactly the horizon, 100 steps
    terminated = out["terminated"][..., 0]
    for i in range(4):
        ends = torch.nonzero(done[i]).flatten().tolist()
        for start, end in zip([0] + [e + 1 for e in ends[:-1]], ends):
            length = end - start + 1
            assert torch.equal(steps[i, start:end + 1], torch.arange(1, length + 1))
            assert length == 100 if not terminated[i, end] else length <= 100
    drops = out["terminated"][..., 0]
    assert (out["reward"][..., 0][drops] < -4).all()  # the -5 drop penalty
    # the others run on untouched: the first k simulations alone, without the others' resets, step alike
    actions = random_actions(env, 230, seed=2)
    for k in (1, 2, 3):
        alone = drive(make_env("pen", num_envs=k, seed=0), actions[:, :k])
        assert torch.equal(alone["observation"], out["observation"][:k])


def test_a_finished_simulation_redraws_its_randomisation_and_object_scales():
    """Partial reset: simulation k's new episode draws a fresh door (and object scale) from the spec's
    ranges; the others' fields stay."""
    env = make_env("door", num_envs=3, seed=0, mass_scale=[0.5, 1.5], threads=1)
    frame = env.batch.model.body("frame").id
    td = env.reset()
    door, mass = env._fields["body_pos"][:, frame].copy(), env.mass_scales.copy()
    env.step_count[0] = env.horizon - 1  # simulation 0 ends its episode at the next step, the others do not
    td = env.step_and_maybe_reset(td.set("action", torch.zeros(3, 28)))[1]
    assert env.step_count.tolist() == [0, 1, 1]
    assert (env._fields["body_pos"][0, frame] != door[0]).all() and (env.mass_scales[0] != mass[0])
    np.testing.assert_array_equal(env._fields["body_pos"][1:, frame], door[1:])
    np.testing.assert_array_equal(env.mass_scales[1:], mass[1:])
    low, high = np.array([SPEC_RANDOMISATION["door"]["body_pos", "frame", i] for i in range(3)]).T
    assert ((low <= env._fields["body_pos"][0, frame]) & (env._fields["body_pos"][0, frame] <= high)).all()
    assert 0.5 <= env.mass_scales[0] <= 1.5
    env.reset()
    assert not np.allclose(env.mass_scales, mass)  # and a full reset draws every scale anew


# ../shared/spec/ADROIT.md, "Initial-state randomisation": (field, body or site, component) -> (low, high)
SPEC_RANDOMISATION = {
    "relocate": {("body_pos", "Object", 0): (-0.15, 0.15), ("body_pos", "Object", 1): (-0.15, 0.3),
                 ("site_pos", "target", 0): (-0.2, 0.2), ("site_pos", "target", 1): (-0.2, 0.2),
                 ("site_pos", "target", 2): (0.15, 0.35)},
    "door": {("body_pos", "frame", 0): (-0.3, -0.2), ("body_pos", "frame", 1): (0.25, 0.35),
             ("body_pos", "frame", 2): (0.252, 0.35)},
    "hammer": {("body_pos", "nail_board", 2): (0.1, 0.25)},
    "pen": {("euler", "target", 0): (-1.0, 1.0), ("euler", "target", 1): (-1.0, 1.0),
            ("euler", "target", 2): (0.0, 0.0)},
}


@pytest.mark.parametrize("task", list(TASKS))
def test_reset_randomisation_ranges(task):
    """Every randomised model field lands in the spec's range, spread over it, redrawn at the next reset."""
    env = make_env(task, num_envs=256, seed=1, threads=1)

    def drawn(field, name, component):
        if field == "euler":
            return quat2euler(env._fields["body_quat"][:, env.task.body(name)])[:, component]
        index = env.task.body(name) if field == "body_pos" else env.task.site(name)
        return env._fields[field][:, index, component].copy()

    env.reset()
    first = {key: drawn(*key) for key in SPEC_RANDOMISATION[task]}
    env.reset()
    for key, (low, high) in SPEC_RANDOMISATION[task].items():
        values = first[key]
        assert values.min() >= low - 1e-9 and values.max() <= high + 1e-9, key
        if high > low:  # uniform over the range: it reaches near both ends, and a new reset draws anew
            assert values.min() < low + 0.05 * (high - low) and values.max() > high - 0.05 * (high - low), key
            assert not np.allclose(drawn(*key), values), key


def test_mass_and_size_variations():
    env = make_env("relocate", num_envs=8, seed=0, mass_scale=2.0, size_scale=[0.8, 1.2])
    env.reset()
    b = env.task.obj
    base_mass = env.batch.model.body_mass[b]
    np.testing.assert_allclose(env._fields["body_mass"][:, b], 2 * base_mass)
    radius = env._fields["geom_size"][:, env.scaling.geoms[0], 0]
    np.testing.assert_allclose(radius / 0.035, env.size_scales)
    # a solid sphere's inertia, 2/5 m r^2 about each axis, with the drawn mass and radius (the model's own
    # ball, from its MJCF, is 2/5 m r^2 to 2e-6)
    sphere = 0.4 * env._fields["body_mass"][:, b] * radius**2
    np.testing.assert_allclose(env._fields["body_inertia"][:, b], np.repeat(sphere[:, None], 3, 1), rtol=1e-5)
    assert env.size_scales.min() >= 0.8 and env.size_scales.max() <= 1.2 and env.size_scales.std() > 0
    # a heavier ball falls the same but weighs more on the table: the sim still steps
    td = env.rand_step(env.reset())
    assert torch.isfinite(td["next", "observation"]).all()
    with pytest.raises(ValueError, match=r"mass_scale must be a positive number, got -1$"):
        make_env("relocate", mass_scale=-1)
    with pytest.raises(ValueError, match=r"mass_scale must be positive with low <= high, got \[0, 2\]$"):
        make_env("relocate", mass_scale=[0, 2])
    with pytest.raises(ValueError, match="size_scale must be a number or"):
        make_env("relocate", size_scale="big")


def test_a_resized_ball_starts_resting_on_the_table_and_a_resized_hammer_keeps_its_balance_point():
    heights = {}
    for scale in (0.7, 1.0, 1.3):
        env = make_env("relocate", num_envs=1, seed=0, size_scale=scale, threads=1)
        td = env.reset()
        start = env.sim_model_data(0)[1].xpos[env.task.obj, 2]
        for _ in range(30):  # no action: the ball should neither drop onto nor pop out of the table
            td["action"] = torch.zeros(1, env.task.act_dim)
            td = env.step(td)["next"]
        heights[scale] = start, env.sim_model_data(0)[1].xpos[env.task.obj, 2]
    for scale, (start, after) in heights.items():
        assert start == pytest.approx(0.035 * scale, abs=1e-9)  # the centre one radius above the table
        assert after - start == pytest.approx(heights[1.0][1] - heights[1.0][0], abs=3e-4)  # settles as at 1.0
    hammer = make_env("hammer", num_envs=2, seed=0, size_scale=1.5, threads=1)
    hammer.reset()
    body = hammer.batch.model.body(hammer.task.object_body).id
    np.testing.assert_allclose(hammer._fields["body_ipos"][:, body], 1.5 * hammer.batch.model.body_ipos[[body, body]])


def test_a_resized_ball_earns_the_lifted_bonus_only_when_lifted():
    """The shaped reward's "lifted" term: the ball's centre above 0.04 m, 5 mm above its rest at the
    modelled size; a ball of size 1.2 rests at 0.042 m, so its threshold is 0.047 m."""
    env = make_env("relocate", num_envs=4, seed=0, size_scale=1.2, threads=1)
    env.reset()
    env._sim.qpos[:, 32] = [0.0, 0.004, 0.0045, 0.006]  # the ball's height above its start (0.042 m)
    env.batch.forward()
    obj, palm, target = (env._sim.xpos[:, env.task.obj], env._sim.site_xpos[:, env.task.palm],
                         env._sim.site_xpos[:, env.task.target])
    np.testing.assert_allclose(obj[:, 2], [0.042, 0.046, 0.0465, 0.048], atol=1e-12)
    d = lambda x: np.linalg.norm(x, axis=1)  # noqa: E731
    assert (d(obj - target) > 0.1).all()  # no goal bonus in the way
    lifted = np.array([0.0, 0.0, 0.0, 1.0])
    expected = -0.1 * d(palm - obj) + lifted * (1.0 - 0.5 * d(palm - target) - 0.5 * d(obj - target))
    np.testing.assert_allclose(env.task.evaluate(env._sim, env.size_scales).shaped_reward, expected, rtol=1e-12)
    # stepped: a ball of size 1.2 left on the table earns no bonus (before, 0.04 m paid it at rest)
    td = env.reset()
    for _ in range(20):
        td = env.step(td.set("action", torch.zeros(4, 30)))["next"]
    palm_obj = d(env._sim.site_xpos[:, env.task.palm] - env._sim.xpos[:, env.task.obj])
    np.testing.assert_allclose(td["reward"][:, 0].numpy(), -0.1 * palm_obj, rtol=1e-5)

def _scaled_by_mujoco(task: str, size: float, drawn: mujoco.MjModel) -> mujoco.MjModel:
    """The task's model with its object's geoms, sites and centre of mass scaled in the MJCF, compiled by
    MuJoCo, its bodies placed as in drawn (a reset's model): what dexrl's per-simulation edit of the
    compiled model must amount to."""
    spec = mujoco.MjSpec.from_file(str(asset_dir() / f"adroit_{task}.xml"))
    body = spec.body(TASKS[task].object_body)
    for part in (*body.geoms, *body.sites):
        part.size, part.pos = np.array(part.size) * size, np.array(part.pos) * size
    if body.explicitinertial:  # else MuJoCo computes it from the scaled geoms
        body.ipos = np.array(body.ipos) * size
    model = spec.compile()
    # the reset's draws, the scaled inertia, dexrl's servo gains (dexrl.envs.model): all but the geometry
    for field in ("body_pos", "body_quat", "body_mass", "body_inertia", "actuator_gainprm", "actuator_biasprm"):
        getattr(model, field)[:] = getattr(drawn, field)
    mujoco.mj_setConst(model, mujoco.MjData(model))  # the constants that follow from them, as the env's reset does
    return model


@pytest.mark.parametrize("task", ["relocate", "hammer", "pen"])
@pytest.mark.parametrize("size", [0.7, 1.3])
def test_a_resized_object_collides_as_one_built_at_that_size(task, size):
    """Contacts between the hand and a resized object, and the step they give, are those of the object made
    that size in the MJCF: MuJoCo tests the bodies' bounding boxes (bvh_aabb) before the geoms, and those must
    follow the per-simulation geoms (mujoco.batch keeps them so), or a finger inside a grown object's surface
    but outside its old box touches nothing."""
    env = make_env(task, num_envs=1, seed=0, size_scale=size, threads=1)
    env.reset()
    ours = env.batch.get_model(0)
    body = ours.body(TASKS[task].object_body).id
    ref = _scaled_by_mujoco(task, size, ours)
    boxes = slice(ours.body_bvhadr[body], ours.body_bvhadr[body] + ours.body_bvhnum[body])
    np.testing.assert_allclose(ours.bvh_aabb[boxes], ref.bvh_aabb[boxes], atol=1e-9)

    geoms = set(np.flatnonzero(ours.geom_bodyid == body))
    joints = [ours.joint(f"OBJ{axis}").qposadr[0] for axis in ("Tx", "Ty", "Tz", "Rx", "Ry", "Rz")]
    data, ref_data = mujoco.MjData(ours), mujoco.MjData(ref)
    mujoco.mj_forward(ours, data)
    to_palm = data.site_xpos[ours.site("S_grasp").id] - data.xpos[body]
    rng, touched = np.random.default_rng(0), 0
    for _ in range(300):  # the object about the palm, turned every way
        qpos = np.zeros(ours.nq)
        qpos[joints[:3]], qpos[joints[3:]] = to_palm + rng.normal(0, 0.05, 3), rng.uniform(-np.pi, np.pi, 3)
        pairs = []
        for model, d in ((ours, data), (ref, ref_data)):
            d.qpos[:] = qpos
            mujoco.mj_forward(model, d)
            pairs.append(sorted((c.geom1, c.geom2) for c in d.contact[:d.ncon] if {c.geom1, c.geom2} & geoms))
        assert pairs[0] == pairs[1]
        touched += bool(pairs[1])
        if pairs[1]:  # and the simulation steps from there as MuJoCo's own model does
            env.batch.state[:] = 0
            env.batch.bind("qpos")[0] = qpos
            env.batch.step(nstep=1)
            mujoco.mj_resetData(ref, ref_data)
            ref_data.qpos[:] = qpos
            mujoco.mj_step(ref, ref_data)
            np.testing.assert_allclose(env.batch.bind("qvel")[0], ref_data.qvel, rtol=0, atol=1e-9)
    assert touched > 50  # the poses do bring hand and object into contact


def test_every_scaling_starts_from_the_same_initial_states():
    """A robustness grid's cells differ in the object alone: the same seed draws the same ball and target
    positions whatever its mass and size, reset after reset."""
    def starts(mass, size):
        env = make_env("relocate", num_envs=4, seed=0, mass_scale=mass, size_scale=size, threads=1)
        draws = []
        for _ in range(2):
            env.reset()
            draws.append(np.concatenate([env._fields["body_pos"][:, env.task.obj, :2],
                                         env._fields["site_pos"][:, env.task.site("target")]], 1))
        return np.stack(draws)

    nominal = starts(1.0, 1.0)
    assert not np.array_equal(nominal[0], nominal[1])  # each reset draws anew
    for mass, size in ((10.0, 1.0), (1.0, 0.5), (0.5, [0.8, 1.2])):
        np.testing.assert_array_equal(starts(mass, size), nominal)


def test_a_resized_hammer_starts_above_the_table_as_at_its_size():
    """Its placement scales about the table: a larger hammer does not start inside it."""
    for scale in (0.7, 1.5):
        env = make_env("hammer", num_envs=1, seed=0, size_scale=scale, threads=1)
        env.reset()
        model, data = env.sim_model_data(0)
        body = model.body(env.task.object_body).id
        assert data.xpos[body, 2] == pytest.approx(0.035 * scale, abs=1e-9)
        touching = [c for c in data.contact[:data.ncon] if body in model.geom_bodyid[[c.geom1, c.geom2]]]
        assert touching == []


def test_a_recorded_state_gets_the_object_scales_as_a_reset_does():
    """Replays (dexrl-demos replay, DDPGfD's demo transitions) run in the env's varied world, not the nominal one."""
    env = make_env("relocate", num_envs=3, seed=0, mass_scale=2.0, size_scale=[0.8, 1.2], threads=1)
    model, b = env.batch.model, env.task.obj
    obj_pos = np.array([[0.1, 0.2, 0.035], [-0.1, 0.25, 0.035], [0.0, 0.15, 0.035]])
    env.reset_to_state(model.qpos0, np.zeros(model.nv), obj_pos=obj_pos, target_pos=np.array([0.0, -0.2, 0.25]))
    np.testing.assert_allclose(env._fields["body_mass"][:, b], 2 * model.body_mass[b])
    size = env.size_scales
    assert size.min() >= 0.8 and size.max() <= 1.2 and size.std() > 0
    np.testing.assert_allclose(env._fields["geom_size"][:, env.scaling.geoms[0], 0], 0.035 * size)
    # x and y as recorded; the height of a ball of radius 0.035 * size resting on the table
    np.testing.assert_allclose(env._fields["body_pos"][:, b, :2], obj_pos[:, :2])
    np.testing.assert_allclose(env._fields["body_pos"][:, b, 2],
                               model.body_pos[b, 2] + (size - 1) * env.task.object_rest_height)


def test_door_size_is_refused_but_its_mass_scales():
    with pytest.raises(ValueError, match=r"size_scale must be 1 for door, got 1.2: the door panel hangs on a hinge"):
        make_env("door", size_scale=1.2)
    with pytest.raises(ValueError, match=r"size_scale must be 1 for door, got \[0.9, 1.1\]"):
        make_env("door", size_scale=[0.9, 1.1])
    env = make_env("door", num_envs=2, seed=0, mass_scale=2.0, threads=1)
    env.reset()
    assert np.all(env.mass_scales == 2.0)
    model = env.batch.model
    panel = model.jnt_bodyid[model.joint("door_hinge").id]  # the body that swings on the hinge
    heavier = env._fields["body_mass"] != model.body_mass  # each simulation's masses against the model's
    assert [np.flatnonzero(row).tolist() for row in heavier] == [[panel], [panel]]  # the panel's only
    np.testing.assert_allclose(env._fields["body_mass"][:, panel], 2 * model.body_mass[panel])


def test_scales_must_be_a_number_or_a_pair_of_numbers():
    assert make_env("relocate", size_scale=np.float32(1.1)).scaling.size_range == pytest.approx((1.1, 1.1))
    for bad in ("12", True, [1.0, 2.0, 3.0], [True, 2.0], None):
        with pytest.raises(ValueError, match=r"size_scale must be a number or \[low, high\], got "):
            make_env("relocate", size_scale=bad)


def test_recorded_states_that_do_not_fit_are_refused_by_name():
    env = make_env("hammer", num_envs=2, seed=0, threads=1)
    nq, nv = env.batch.model.nq, env.batch.model.nv
    with pytest.raises(ValueError, match=r"hammer: recorded state qpos must have shape \(33,\) or \(2, 33\) "
                                         r"\(one per simulation\), got \(34,\)"):
        env.reset_to_state(np.zeros(nq + 1), np.zeros(nv), board_pos=np.zeros(3))
    with pytest.raises(ValueError, match=r"hammer: a recorded state needs board_pos besides qpos and qvel"):
        env.reset_to_state(np.zeros(nq), np.zeros(nv))
    with pytest.raises(ValueError, match=r"hammer has no state field\(s\) \['nail_pos'\]; expected board_pos "
                                         r"\(and, not read, target_pos\)"):
        env.reset_to_state(np.zeros(nq), np.zeros(nv), board_pos=np.zeros(3), nail_pos=np.zeros(3))
    with pytest.raises(ValueError, match=r"door has no state field\(s\) \['board_pos'\]; expected door_body_pos$"):
        make_env("door", threads=1).reset_to_state(np.zeros(30), np.zeros(30), board_pos=np.zeros(3))
    with pytest.raises(ValueError, match=r"hammer: recorded state board_pos must have shape \(3,\) or \(2, 3\)"):
        env.reset_to_state(np.zeros(nq), np.zeros(nv), board_pos=np.zeros(2))
    with pytest.raises(ValueError, match=r"hammer: recorded state qvel has non-finite values"):
        env.reset_to_state(np.zeros(nq), np.full(nv, np.nan), board_pos=np.zeros(3))
    qvel = np.zeros((2, nv))
    qvel[1, 0] = 1e12  # finite, but MuJoCo resets a state this fast
    with pytest.raises(ValueError, match=r"hammer: MuJoCo cannot simulate the recorded state of simulation\(s\) \[1\]"):
        env.reset_to_state(np.zeros(nq), qvel, board_pos=np.zeros(3))
    board = np.array([[0.05, 0.0, 0.2], [0.05, 0.0, 0.15]])  # one per simulation; target_pos is not read
    env.reset_to_state(np.zeros(nq), np.zeros(nv), board_pos=board, target_pos=np.zeros(3))
    np.testing.assert_array_equal(env._fields["body_pos"][:, env.batch.model.body("nail_board").id], board)


def test_quaternions_convert_as_mujoco_does_and_a_zero_one_is_the_identity():
    quats = np.random.default_rng(0).normal(size=(5, 4)) * 3  # not unit length: the conversion normalises
    for q, mat in zip(quats, quat2mat(quats)):
        expected = np.zeros(9)
        mujoco.mju_quat2Mat(expected, q / np.linalg.norm(q))
        np.testing.assert_allclose(mat, expected.reshape(3, 3), atol=1e-12)
    np.testing.assert_array_equal(quat2mat(np.zeros((2, 4))), np.broadcast_to(np.eye(3), (2, 3, 3)))
    np.testing.assert_array_equal(quat2mat([0.0, 0.0, 0.0, 0.0]), np.eye(3))  # a list, not an array


def test_nan_action_resets_only_that_simulation():
    env = make_env("door", num_envs=3, seed=0)
    td = env.reset()
    for _ in range(3):
        td["action"] = torch.zeros(3, 28)
        _, td = env.step_and_maybe_reset(td)
    action = torch.zeros(3, 28)
    action[1, 4] = float("nan")
    td["action"] = action
    out, td = env.step_and_maybe_reset(td)
    flags = out["next", "invalid_action"][:, 0].tolist()
    assert flags == [False, True, False]
    assert out["next", "done"][:, 0].tolist() == [False, True, False]
    assert out["next", "truncated"][:, 0].tolist() == [False, True, False] and not out["next", "terminated"].any()
    assert td["step_count"][:, 0].tolist() == [4, 0, 4]
    assert torch.isfinite(out["next", "observation"]).all()
    # the NaN action's step applied the zero action (each actuator mid-range), as the same env stepping zeros
    same = make_env("door", num_envs=3, seed=0)
    td = same.reset()
    for _ in range(4):
        td["action"] = torch.zeros(3, 28)
        zeros, td = same.step_and_maybe_reset(td)
    assert torch.equal(out["next", "observation"], zeros["next", "observation"])


def test_unstable_simulation_is_flagged_and_reset():
    env = make_env("hammer", num_envs=2, seed=0)
    td = env.reset()
    env._sim.qvel[0] = 1e12  # a state that blows up
    td["action"] = torch.zeros(2, 26)
    out, td = env.step_and_maybe_reset(td)
    assert out["next", "unstable"][:, 0].tolist() == [True, False]
    # terminated, not truncated: the next observation is MuJoCo's restart, which no learner may bootstrap from
    assert out["next", "terminated"][:, 0].tolist() == [True, False]
    assert out["next", "done"][:, 0].tolist() == [True, False] and not out["next", "truncated"].any()
    assert td["step_count"][:, 0].tolist() == [0, 1]
    assert np.isfinite(env._sim.qpos).all()
    # a restarted simulation stepped on without an env reset: a second divergence is flagged too
    # (MuJoCo's restart clears its warning count before counting the new one, so the count stays 1)
    for _ in range(2):
        env._sim.qvel[0] = 1e12
        out = env.step(out["next"].set("action", torch.zeros(2, 26)))
        assert out["next", "unstable"][:, 0].tolist() == [True, False]


def test_bad_input_messages():
    with pytest.raises(ValueError, match="unknown task 'drawer'; valid tasks: relocate, pen, door, hammer"):
        make_env("drawer")
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1, got 0"):
        make_env("door", num_envs=0)
    with pytest.raises(ValueError, match="unknown reward 'dense'; valid rewards: shaped, sparse"):
        make_env("door", reward="dense")
    options = r"make_env got unknown option\(s\) \['mass'\]; valid options: \['mass_scale', 'size_scale', 'threads'\]"
    with pytest.raises(TypeError, match=options):
        make_env("door", mass=2)
    with pytest.raises(ValueError, match="seed must be an integer >= 0 or None, got -1"):
        make_env("door", seed=-1)
    with pytest.raises(ValueError, match=r"threads must be an integer >= 0 \(0: all cores\), got True"):
        make_env("door", threads=True)
    env = make_env("door", num_envs=2)
    td = env.reset()
    td["action"] = torch.zeros(2, 30)
    with pytest.raises(ValueError, match=r"action must have shape \(2, 28\).*got \(2, 30\)"):
        env.step(td)
