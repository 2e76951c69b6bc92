"""The NPG/DAPG agent: its update when the sparse reward gives no signal, its advantages and value
targets against a hand computation, and its options reaching the parts that use them."""

import warnings

import numpy as np
import pytest
import torch
from shared_data import DOOR_DEMOS, needs_shared

from dexrl.algorithms import PolicyGradientAgent
from dexrl.collectors import EpisodeSampler, EpisodeStats
from dexrl.config import PolicyGradientConfig
from dexrl.demos import load_demos
from dexrl.envs import make_env


def no_reward_batch(agent, env):
    """Door episodes with the sparse reward, which the cloned policy never earns."""
    batch = EpisodeSampler(env, agent.actor, 2).sample()
    assert batch["next", "reward"].abs().sum() == 0
    return batch


def demo_log_likelihood(agent) -> float:
    with torch.no_grad():
        dist = agent.actor.get_dist(agent.demos.clone())
        return dist.log_prob(agent.demos["action"]).mean().item()


@needs_shared
@pytest.mark.parametrize("weighting", ["paper", "constant"])
def test_no_reward_signal_never_steps_along_noise(weighting):
    torch.manual_seed(0)
    demos = load_demos(DOOR_DEMOS, "door")[:2]
    cfg = PolicyGradientConfig(bc_epochs=1, weighting=weighting, lam0=0.1 if weighting == "paper" else 0.01)
    env = make_env("door", num_envs=2, reward="sparse", seed=0, threads=1)
    agent = PolicyGradientAgent(cfg, env, demos)
    agent.pretrain()
    batch = no_reward_batch(agent, env)
    before = [p.detach().clone() for p in agent.policy.parameters()]
    likelihood = demo_log_likelihood(agent)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        metrics = agent.update(batch)
    assert metrics["npg/rl_signal"] == 0.0
    moved = any(not torch.equal(a, b) for a, b in zip(before, agent.policy.parameters()))
    if weighting == "paper":
        # w = lam0 lam1^k max A = 0: no gradient at all, so no step (not a delta-sized step along noise)
        assert metrics["npg/demo_weight"] == 0.0 and metrics["npg/skipped"] == 1.0 and not moved
        assert any("NPG update skipped" in str(w.message) for w in caught)
    else:
        # the constant weight keeps the demo term: a natural step towards the demonstrations
        assert metrics["npg/skipped"] == 0.0 and moved
        assert demo_log_likelihood(agent) > likelihood


@needs_shared
def test_flat_advantages_whiten_steps_along_the_baselines_noise_as_mjrl():
    """flat_advantages="whiten" (mjrl): the same no-reward batch gets unit-scale advantages, so the
    paper's weight max A is no longer 0 and a full step is taken along the baseline's error."""
    torch.manual_seed(0)
    demos = load_demos(DOOR_DEMOS, "door")[:2]
    env = make_env("door", num_envs=2, reward="sparse", seed=0, threads=1)
    agent = PolicyGradientAgent(PolicyGradientConfig(bc_epochs=1, flat_advantages="whiten"), env, demos)
    agent.pretrain()
    batch = no_reward_batch(agent, env)
    before = [p.detach().clone() for p in agent.policy.parameters()]
    metrics = agent.update(batch)
    assert metrics["npg/rl_signal"] == 0.0 and metrics["npg/skipped"] == 0.0
    assert metrics["npg/demo_weight"] > 0.0  # 0.1 x the largest whitened advantage
    assert any(not torch.equal(a, b) for a, b in zip(before, agent.policy.parameters()))


@needs_shared
@pytest.mark.parametrize("whiten", [True, False])
def test_the_papers_demo_weight_is_lam0_times_the_largest_advantage(whiten):
    """Iteration 1 (k = 0): w = 0.1 x max A, over the whitened advantages or, with
    whiten_advantages=False, over the raw GAE advantages (eq. 6 as written)."""
    torch.manual_seed(0)
    demos = load_demos(DOOR_DEMOS, "door")[:2]
    env = make_env("door", num_envs=2, reward="shaped", seed=0, threads=1)
    agent = PolicyGradientAgent(PolicyGradientConfig(bc_epochs=1, whiten_advantages=whiten), env, demos)
    agent.pretrain()
    batch = EpisodeSampler(env, agent.actor, 2).sample()
    with torch.no_grad():
        advantage = agent.gae(batch.clone())["advantage"][batch["mask"]]
    expected = (advantage - advantage.mean()) / (advantage.std() + 1e-6) if whiten else advantage
    metrics = agent.update(batch)
    assert metrics["npg/rl_signal"] == 1.0 and metrics["npg/skipped"] == 0.0
    assert metrics["npg/demo_weight"] == pytest.approx(0.1 * expected.max().item(), rel=1e-6)
    # CG from x0 = 0 leaves x'Fx = x'g up to float32 rounding, so eq. 4's step has the quadratic KL delta / 2;
    # on the raw advantages the rounding leaves 1.6 % on an AMD EPYC, under 1 % on Intel Xeons
    assert metrics["npg/predicted_kl"] == pytest.approx(agent.cfg.step_size / 2, rel=5e-2)
    assert metrics["npg/step_norm"] > 0 and metrics["npg/grad_norm"] > 0
    # door's shaped reward is negative until the door moves and the baseline starts at 0: every raw
    # advantage is negative, and so is eq. 6's weight as written, which pushes away from the demos
    assert (metrics["npg/demo_weight"] > 0.0) == whiten


@needs_shared
def test_bc_candidates_keeps_the_clone_whose_rollouts_score_best():
    """Most successes first, then the highest return; one candidate needs no rollouts."""
    torch.manual_seed(0)
    demos = load_demos(DOOR_DEMOS, "door")[:2]
    env = make_env("door", num_envs=2, reward="sparse", seed=0, threads=1)
    scores = [(0.0, 3.0), (0.01, 0.5), (0.01, 2.0), (0.0, 9.0)]  # candidate 2 should win
    seen = []

    def rollouts():
        seen.append({k: v.clone() for k, v in agent.policy.state_dict().items()})
        success, mean_return = scores[len(seen) - 1]
        episodes = 100
        return EpisodeStats(success=torch.arange(episodes) < success * episodes,
                            returns=torch.full((episodes,), mean_return), lengths=torch.full((episodes,), 200),
                            goal_steps=torch.zeros(episodes, dtype=torch.long))

    agent = PolicyGradientAgent(PolicyGradientConfig(bc_epochs=1, bc_candidates=4), env, demos)
    metrics = agent.pretrain(rollouts)
    assert len(seen) == 4 and metrics["bc/chosen_candidate"] == 2
    assert metrics["bc/chosen_success_rate"] == 0.01 and metrics["bc/chosen_return"] == 2.0
    assert [metrics[f"bc/candidate{i}_success_rate"] for i in range(4)] == [0.0, 0.01, 0.01, 0.0]
    assert [metrics[f"bc/candidate{i}_return"] for i in range(4)] == [3.0, 0.5, 2.0, 9.0]
    final = agent.policy.state_dict()
    assert all(torch.equal(final[k], seen[2][k]) for k in final)
    assert not torch.equal(seen[0]["layers.0.weight"], seen[1]["layers.0.weight"])  # a fresh init each
    assert torch.equal(seen[0]["in_shift"], seen[3]["in_shift"])  # the demos' normalisation stays

    single = PolicyGradientAgent(PolicyGradientConfig(bc_epochs=1), env, demos)
    assert "bc/chosen_candidate" not in single.pretrain()  # no rollouts asked for
    several = PolicyGradientAgent(PolicyGradientConfig(bc_epochs=1, bc_candidates=2), env, demos)
    with pytest.raises(ValueError, match="algo.bc_candidates=2 needs rollouts"):
        several.pretrain()


@needs_shared
@pytest.mark.parametrize("cg_stop", ["absolute", "relative"])
def test_the_absolute_cg_stop_sees_mjrls_gradient_scale(cg_stop):
    """mjrl's DAPG: all_adv = 1e-2 [A / std(A), λ0 λ1^k 1], g = sample_coef ∇ mean over RL and demo
    samples of log π · all_adv, sample_coef = (n_rl + n_demo) / n_rl. With cg_stop=absolute (its fixed
    r·r < 1e-10 test) NPG receives that gradient; with the relative stop, DAPGLoss's own scale (sums over
    the RL samples' count), 100 times it."""
    torch.manual_seed(0)
    demos = load_demos(DOOR_DEMOS, "door")[:2]
    env = make_env("door", num_envs=2, reward="shaped", seed=0, threads=1)
    cfg = PolicyGradientConfig(bc_epochs=1, weighting="constant", lam0=0.01, cg_stop=cg_stop)
    agent = PolicyGradientAgent(cfg, env, demos)
    agent.pretrain()
    batch = EpisodeSampler(env, agent.actor, 2).sample()
    mask = batch["mask"]
    with torch.no_grad():
        advantage = agent.gae(batch.clone())["advantage"][mask][:, 0]
    whitened = (advantage - advantage.mean()) / (advantage.std() + 1e-6)
    rl, demo = batch[mask], agent.demos
    all_adv = 1e-2 * torch.cat([whitened / (whitened.std(correction=0) + 1e-8),
                                torch.full((demo.batch_size[0],), 0.01)])  # λ0 λ1^0
    log_prob = torch.cat([agent.actor.get_dist(td.select("observation").clone()).log_prob(td["action"])
                          for td in (rl, demo)])
    params = list(agent.policy.parameters())
    sample_coef = all_adv.shape[0] / rl.batch_size[0]
    mjrl = sample_coef * torch.cat([g.flatten() for g in torch.autograd.grad((log_prob * all_adv).mean(), params)])
    received = []
    take_step = agent.optimizer.step

    def step(objective, kl):
        received.append(torch.cat([g.flatten() for g in torch.autograd.grad(objective, params, retain_graph=True)]))
        return take_step(objective, kl)

    agent.optimizer.step = step
    agent.update(batch)
    scale = 1.0 if cg_stop == "absolute" else 100.0
    expected = mjrl * scale
    # float32 sums in another order: elements near 0 differ by up to about 1e-7 of the largest (AMD EPYC)
    torch.testing.assert_close(received[0], expected, rtol=1e-4, atol=1e-5 * expected.abs().max().item())


def test_advantages_and_value_targets_against_a_hand_computation():
    """GAE(γ, λ) and the discounted returns the baseline is fitted to, with a baseline of constant value c,
    on two pen episodes: one dropped at step 30 (terminated: no bootstrap; its successor's steps are masked
    out), one truncated at the horizon (bootstrapped from V = c)."""
    torch.manual_seed(0)
    env = make_env("pen", num_envs=2, reward="shaped", seed=0, threads=1)
    cfg = PolicyGradientConfig(bc_epochs=0, lam0=0.0, whiten_advantages=False)
    agent = PolicyGradientAgent(cfg, env)
    c, gamma, lam, T, drop = 2.5, cfg.gamma, cfg.gae_lambda, env.horizon, 30
    with torch.no_grad():
        agent.value.mlp[-1].weight.zero_()
        agent.value.mlp[-1].bias.fill_(c)
    batch = EpisodeSampler(env, agent.actor, 2).sample()
    reward = torch.randn(2, T, generator=torch.Generator().manual_seed(1))
    terminated, truncated = torch.zeros(2, T, dtype=torch.bool), torch.zeros(2, T, dtype=torch.bool)
    terminated[0, drop], truncated[1, T - 1] = True, True
    batch["next", "reward"], batch["next", "terminated"] = reward[..., None], terminated[..., None]
    batch["next", "truncated"], batch["next", "done"] = truncated[..., None], (terminated | truncated)[..., None]
    batch["mask"] = torch.arange(T).expand(2, T) <= torch.tensor([[drop], [T - 1]])

    advantages, targets = [], []
    for row, last in ((0, drop), (1, T - 1)):
        r = reward[row, : last + 1].double().tolist()
        bootstrap = 0.0 if row == 0 else c
        a = g = 0.0
        for t in reversed(range(last + 1)):
            next_value = bootstrap if t == last else c
            a = r[t] + gamma * next_value - c + gamma * lam * a  # δ_t + γλ A_{t+1}
            g = r[t] + gamma * g  # the returns restart at each episode's end and never bootstrap (mjrl)
            advantages.insert(len(advantages) - (last - t), a)
            targets.insert(len(targets) - (last - t), g)

    seen, loss = {}, agent.loss

    def recording_loss(inputs):
        seen["rl"] = inputs["rl"].clone()
        return loss(inputs)

    def recording_fit(obs, step_count, returns):
        seen["fit"] = step_count, returns
        return {}

    agent.loss, agent.value_fitter.fit = recording_loss, recording_fit
    agent.update(batch)
    torch.testing.assert_close(seen["rl"]["advantage"].double(), torch.tensor(advantages, dtype=torch.float64),
                               rtol=1e-5, atol=1e-5)
    step_count, returns = seen["fit"]
    torch.testing.assert_close(returns[:, 0].double(), torch.tensor(targets, dtype=torch.float64),
                               rtol=1e-5, atol=1e-5)
    assert torch.equal(step_count, batch["step_count"][batch["mask"]]) and len(step_count) == drop + 1 + T


def test_the_npg_options_of_its_parts_reach_them():
    """Each setting of the optimizer, estimator, loss, fitter and policy away from its default, read back from
    the part (the tests of those parts check what each does; the BC and advantage settings act in pretrain and
    update, whose tests set them)."""
    env = make_env("door", num_envs=1, seed=0, threads=1)
    cfg = PolicyGradientConfig(bc_epochs=0, lam0=0.3, lam1=0.8, weighting="constant", step_size=0.2, damping=0.02,
                               cg_iters=7, step_rule="kl", cg_init="gradient", cg_stop="absolute", gamma=0.9,
                               gae_lambda=0.8, value_epochs=3, value_batch_size=16, value_lr=2e-3,
                               value_weight_decay=5e-3, hidden_sizes=(8, 4), init_log_std=-0.5, min_log_std=-2.0)
    agent = PolicyGradientAgent(cfg, env, demos=[{"observations": np.zeros((3, 39)), "actions": np.zeros((3, 28))}])
    opt, loss, fitter = agent.optimizer, agent.loss, agent.value_fitter
    assert (opt.step_size, opt.damping, opt.cg_iters, opt.step_rule, opt.cg_init, opt.cg_stop) == (
        0.2, 0.02, 7, "kl", "gradient", "absolute")
    assert agent.gae.gamma.item() == pytest.approx(0.9) and agent.gae.lmbda.item() == pytest.approx(0.8)
    assert (loss.weighting, loss.lam0, loss.lam1) == ("constant", 0.3, 0.8)
    assert (fitter.epochs, fitter.batch_size) == (3, 16)
    group = fitter.optimizer.param_groups[0]
    assert (group["lr"], group["weight_decay"]) == (2e-3, 5e-3)
    assert agent.policy.hidden_sizes == (8, 4) and agent.policy.min_log_std == -2.0
    assert torch.equal(agent.policy.log_std.detach(), torch.full((28,), -0.5))
