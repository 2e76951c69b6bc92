"""DAPG and BC losses against hand computations, the Gaussian KL, and the value baseline."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from shared_data import DOOR_DEMOS, expert, needs_shared
from tensordict import TensorDict
from torch.distributions import Normal, kl_divergence

from dexrl.demos.hand_dapg import load_hand_dapg_demos
from dexrl.losses import BCLoss, DAPGLoss, behaviour_cloning, gaussian_kl, set_normalisation_from_demos
from dexrl.policies.gaussian_mlp import GaussianMLP, make_actor
from dexrl.policies.mjrl import load_mjrl_policy
from dexrl.policies.value import ValueBaseline, ValueFitter, make_value_module
from dexrl.skipped_update import SkippedUpdate

OBS, ACT, N_RL, N_DEMO, K = 3, 2, 5, 3, 4


@pytest.fixture
def net():
    torch.manual_seed(0)
    net = GaussianMLP(OBS, ACT, hidden_sizes=(4,), init_log_std=-0.2).double()
    with torch.no_grad():  # a mean far enough from 0 that every parameter matters
        net.layers[-1].weight.normal_()
    return net


@pytest.fixture
def batch():
    g = torch.Generator().manual_seed(1)
    rand = lambda *shape: torch.randn(*shape, generator=g, dtype=torch.float64)
    rl = TensorDict(
        observation=rand(N_RL, OBS), action=rand(N_RL, ACT), advantage=rand(N_RL, 1), batch_size=[N_RL]
    )
    demo = TensorDict(observation=rand(N_DEMO, OBS), action=rand(N_DEMO, ACT), batch_size=[N_DEMO])
    return TensorDict(rl=rl, demo=demo, iteration=torch.tensor(K), batch_size=[])


def grad_of(net, scalar):
    return torch.cat([g.reshape(-1) for g in torch.autograd.grad(scalar, list(net.parameters()))])


def hand_grad_log_prob(net, obs, action):
    """∇θ ln π(a|s) for one sample, with torch.distributions rather than the actor."""
    loc, scale = net(obs[None])
    return grad_of(net, Normal(loc, scale).log_prob(action[None]).sum())


# ---------------------------------------------------------------- DAPG


@pytest.mark.parametrize("weighting", ["paper", "constant"])
def test_dapg_gradient_is_eq6(net, batch, weighting):
    lam0, lam1 = (0.1, 0.95) if weighting == "paper" else (0.01, 0.95)
    out = DAPGLoss(make_actor(net), weighting=weighting, lam0=lam0, lam1=lam1)(batch)

    adv = batch["rl", "advantage"][:, 0]
    if weighting == "paper":
        w = 0.1 * 0.95**K * adv.max()
    else:
        adv = adv / (adv.std(correction=0) + 1e-8)
        w = torch.tensor(0.01 * 0.95**K, dtype=torch.float64)
    torch.testing.assert_close(out["demo_weight"], w)

    rl, demo = batch["rl"], batch["demo"]
    g_aug = sum(hand_grad_log_prob(net, rl["observation"][i], rl["action"][i]) * adv[i] for i in range(N_RL))
    g_aug = g_aug + sum(
        hand_grad_log_prob(net, demo["observation"][i], demo["action"][i]) * w for i in range(N_DEMO)
    )
    torch.testing.assert_close(grad_of(net, -(out["loss_pg"] + out["loss_demo"])), g_aug / N_RL)


def test_dapg_without_demos_is_npg_surrogate(net, batch):
    actor = make_actor(net)
    full = DAPGLoss(actor, lam0=0.0)(batch)
    no_demo = DAPGLoss(actor)(batch.exclude("demo"))
    assert full["loss_demo"].item() == no_demo["loss_demo"].item() == 0.0
    rl = batch["rl"]
    log_prob = Normal(*net(rl["observation"])).log_prob(rl["action"]).sum(-1)
    surrogate = (log_prob * rl["advantage"][:, 0]).mean()
    torch.testing.assert_close(grad_of(net, -no_demo["loss_pg"]), grad_of(net, surrogate))
    torch.testing.assert_close(full["loss_pg"], no_demo["loss_pg"])


def test_dapg_set_keys(net, batch):
    loss = DAPGLoss(make_actor(net))
    loss.set_keys(demo="expert", advantage="adv")
    renamed = TensorDict(
        rl=batch["rl"].clone().rename_key_("advantage", "adv"),
        expert=batch["demo"],
        iteration=batch["iteration"],
    )
    assert ("expert", "observation") in loss.in_keys
    out, default = loss(renamed), DAPGLoss(make_actor(net))(batch)
    assert out["loss_demo"].item() != 0.0
    torch.testing.assert_close(out["loss_pg"], default["loss_pg"])
    torch.testing.assert_close(out["loss_demo"], default["loss_demo"])


# ---------------------------------------------------------------- loss hygiene


def losses_and_inputs(net, batch):
    actor = make_actor(net)
    yield DAPGLoss(actor, weighting="paper"), batch
    yield DAPGLoss(actor, weighting="constant"), batch
    yield BCLoss(actor, loss_type="nll"), batch["demo"]
    yield BCLoss(actor, loss_type="mse"), batch["demo"]


def test_losses_touch_only_their_parameters_and_not_their_input(net, batch):
    # the advantages as a value baseline's output, still in its graph: a loss must treat them as data
    value = ValueBaseline(OBS).double()
    rl = batch["rl"]
    batch["rl", "advantage"] = value(rl["observation"], torch.arange(N_RL, dtype=torch.float64)[:, None])
    for loss_fn, td in losses_and_inputs(net, batch):
        net.zero_grad(set_to_none=True)
        before = td.clone()
        out = loss_fn(td)
        names = list(out.keys())  # a TensorDict's iter() runs over its batch, not its keys
        assert all(k.startswith("loss_") or k == "demo_weight" for k in names)
        assert not any(v.requires_grad for k, v in out.items() if not k.startswith("loss_"))
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        assert all(p.grad is None for p in value.parameters())
        assert all(p.grad is not None for p in net.layers.parameters())
        assert set(td.keys(True, True)) == set(before.keys(True, True))
        assert (td == before).all()
        assert [n for n, _ in loss_fn.named_parameters()] == [
            f"actor_network.{n}" for n, _ in loss_fn.actor_network.named_parameters()
        ]


# ---------------------------------------------------------------- KL


def test_gaussian_kl_closed_form():
    g = torch.Generator().manual_seed(2)
    old_loc, loc = torch.randn(2, 7, 3, generator=g, dtype=torch.float64)
    old_scale, scale = torch.rand(2, 7, 3, generator=g, dtype=torch.float64) + 0.2
    ref = kl_divergence(Normal(old_loc, old_scale), Normal(loc, scale)).sum(-1).mean()
    torch.testing.assert_close(gaussian_kl(old_loc, old_scale, loc, scale), ref)
    assert gaussian_kl(loc, scale, loc, scale).item() == 0.0


# ---------------------------------------------------------------- BC


def gaussian_nll(net, obs, act) -> float:
    """-mean log N(a; mu(s), sigma), written out: sum over action dims of (a - mu)^2 / 2 sigma^2 + log sigma
    + log(2 pi) / 2."""
    with torch.no_grad():
        loc, scale = net(torch.as_tensor(obs, dtype=net.log_std.dtype))
        act = torch.as_tensor(act, dtype=loc.dtype)
        per_dim = (act - loc) ** 2 / (2 * scale**2) + scale.log() + 0.5 * np.log(2 * np.pi)
        return per_dim.sum(-1).mean().item()


@pytest.mark.parametrize("loss_type", ["nll", "mse"])
def test_bc_loss_is_the_demos_negative_log_likelihood_or_the_mean_squared_error(net, batch, loss_type):
    demo = batch["demo"]
    with torch.no_grad():
        net.log_std.copy_(torch.tensor([-0.7, 0.3], dtype=torch.float64))  # unequal spreads: each dim's own
        loss = BCLoss(make_actor(net), loss_type=loss_type)(demo)["loss_bc"].item()
        loc, _ = net(demo["observation"])
    if loss_type == "nll":  # eq. 5: maximum likelihood
        assert loss == pytest.approx(gaussian_nll(net, demo["observation"], demo["action"]), rel=1e-12)
    else:  # the released code: the mean's squared error, averaged over samples and action dims
        assert loss == pytest.approx(((loc - demo["action"]) ** 2).mean().item(), rel=1e-12)


@pytest.fixture(scope="module")
def door_subset():
    demos = load_hand_dapg_demos(DOOR_DEMOS)[:4]
    return np.concatenate([d["observations"] for d in demos]), np.concatenate([d["actions"] for d in demos])


@needs_shared
@pytest.mark.parametrize("loss_type", ["nll", "mse"])
def test_bc_on_door_demos(door_subset, loss_type):
    obs, act = door_subset
    torch.manual_seed(0)
    net = GaussianMLP(obs.shape[1], act.shape[1], hidden_sizes=(32, 32))
    set_normalisation_from_demos(net, obs, act)
    data = TensorDict(
        observation=torch.tensor(obs, dtype=torch.float32),
        action=torch.tensor(act, dtype=torch.float32),
        batch_size=[len(obs)],
    )
    loss_fn = BCLoss(make_actor(net), loss_type=loss_type)
    with torch.no_grad():
        initial = loss_fn(data)["loss_bc"].item()
    likelihood = -gaussian_nll(net, obs, act)
    history = behaviour_cloning(
        net, obs, act, epochs=2, loss_type=loss_type, generator=torch.Generator().manual_seed(0)
    )
    assert len(history) == 2
    assert history[-1] < initial
    if loss_type == "nll":  # the demos grew likelier, by a measure of its own
        assert -gaussian_nll(net, obs, act) > likelihood + 1.0
    assert net.log_std.min().item() >= net.min_log_std
    if loss_type == "mse":
        expected = np.maximum(np.log(act.std(0)), net.min_log_std)  # door actuator 4 barely moves: clamped
        torch.testing.assert_close(net.log_std.detach(), torch.tensor(expected, dtype=torch.float32))


def test_set_normalisation_from_demos_matches_numpy():
    rng = np.random.default_rng(3)
    obs, act = rng.normal(2.0, 3.0, (50, OBS)), rng.normal(-1.0, 0.5, (50, ACT))
    net = GaussianMLP(OBS, ACT)
    set_normalisation_from_demos(net, obs, act)
    for name, ref in [
        ("in_shift", obs.mean(0)),
        ("in_scale", obs.std(0)),
        ("out_shift", act.mean(0)),
        ("out_scale", act.std(0)),
    ]:
        np.testing.assert_allclose(getattr(net, name).numpy(), ref, rtol=1e-6)


@needs_shared
def test_door_expert_normalisation_is_the_demos():
    demos = load_hand_dapg_demos(DOOR_DEMOS)
    obs = np.concatenate([d["observations"] for d in demos])
    act = np.concatenate([d["actions"] for d in demos])
    released = load_mjrl_policy(expert("door"))
    net = GaussianMLP(obs.shape[1], act.shape[1])
    set_normalisation_from_demos(net, obs, act)
    for name in ("in_shift", "in_scale", "out_shift", "out_scale"):
        torch.testing.assert_close(getattr(net, name), getattr(released, name), rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------- value baseline


def test_value_features_and_module():
    net = ValueBaseline(2)
    obs = torch.tensor([[[-20.0, 5.0]], [[3.0, 30.0]]])  # [2, 1, 2]
    t = torch.tensor([[[0]], [[500]]])
    feats = net.features(obs, t)
    torch.testing.assert_close(feats[1, 0], torch.tensor([0.3, 1.0, 0.5, 0.25, 0.125, 0.0625]))
    torch.testing.assert_close(feats[0, 0], torch.tensor([-1.0, 0.5, 0.0, 0.0, 0.0, 0.0]))
    td = make_value_module(net)(TensorDict(observation=obs, step_count=t, batch_size=[2, 1]))
    assert td["state_value"].shape == (2, 1, 1)


def synthetic_values(n=2048, obs_dim=4, seed=4):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, obs_dim, generator=g)
    step_count = torch.randint(0, 200, (n, 1), generator=g)
    targets = torch.sin(obs[:, :1]) + obs[:, 1:2] ** 2 + step_count / 100
    return obs, step_count, targets


def test_value_fitter_reduces_mse():
    obs, step_count, targets = synthetic_values()
    torch.manual_seed(0)
    fitter = ValueFitter(ValueBaseline(obs.shape[1]), epochs=20)
    result = fitter.fit(obs, step_count, targets, generator=torch.Generator().manual_seed(0))
    assert result["value_loss_after"] < 0.1 * result["value_loss_before"]
    assert all(p.grad is not None for p in fitter.net.parameters())


def test_value_fitter_skips_non_finite_targets_and_leaves_the_baseline_as_it_was():
    obs, step_count, targets = synthetic_values(n=256)
    targets[5] = float("nan")
    fitter = ValueFitter(ValueBaseline(obs.shape[1]))
    before = copy.deepcopy(fitter.state_dict())
    with pytest.warns(SkippedUpdate, match="value fit skipped: its loss on this iteration's returns is non-finite"):
        result = fitter.fit(obs, step_count, targets)
    assert result["value_skipped"] == 1.0
    assert all(torch.equal(a, b) for a, b in zip(before["net"].values(), fitter.state_dict()["net"].values()))


def test_value_fitter_that_diverges_is_rolled_back():
    obs, step_count, targets = synthetic_values(n=256)
    fitter = ValueFitter(ValueBaseline(obs.shape[1]), lr=1e30)  # Adam's first step overflows the weights
    before = copy.deepcopy(fitter.state_dict())
    with pytest.warns(SkippedUpdate, match="value fit skipped: it diverged"):
        result = fitter.fit(obs, step_count, targets)
    assert result["value_skipped"] == 1.0
    assert all(torch.equal(a, b) for a, b in zip(before["net"].values(), fitter.state_dict()["net"].values()))
    assert fitter.state_dict()["optimizer"]["state"] == before["optimizer"]["state"] == {}


def test_behaviour_cloning_skips_non_finite_steps_and_keeps_the_policy_finite():
    g = torch.Generator().manual_seed(0)
    obs, act = torch.randn(64, 4, generator=g), torch.rand(64, 2, generator=g) * 2 - 1
    obs[3, 1] = float("inf")
    net = GaussianMLP(4, 2, (8,))
    with pytest.warns(SkippedUpdate, match="behaviour cloning skipped 2 minibatch step"):
        losses = behaviour_cloning(net, obs, act, epochs=2, batch_size=16, generator=g)
    assert all(np.isfinite(losses)) and all(torch.isfinite(p).all() for p in net.parameters())


@pytest.mark.parametrize("hidden", [(128, 128), (16, 8, 4)])
def test_value_fitter_hand_gradients_equal_autograd(hidden):
    """The fitter backpropagates by hand for speed; its gradients are autograd's."""
    obs, step_count, targets = synthetic_values(n=64)
    torch.manual_seed(0)
    net = ValueBaseline(obs.shape[1], hidden).double()
    x, y = net.features(obs.double(), step_count), targets.double()
    (net.mlp(x) - y).pow(2).mean().backward()
    expected = [p.grad.clone() for p in net.parameters()]
    net.zero_grad(set_to_none=True)  # so that a gradient left unset fails, not passes with autograd's
    ValueFitter(net)._set_mse_gradients(x, y)
    assert all(p.grad is not None for p in net.parameters())
    for p, g in zip(net.parameters(), expected):
        torch.testing.assert_close(p.grad, g, rtol=1e-10, atol=1e-12)


def test_value_fitter_state_dict_round_trip():
    obs, step_count, targets = synthetic_values()
    torch.manual_seed(0)
    original = ValueFitter(ValueBaseline(obs.shape[1]))
    original.fit(obs, step_count, targets, generator=torch.Generator().manual_seed(1))
    saved = copy.deepcopy(original.state_dict())
    restored = ValueFitter(ValueBaseline(obs.shape[1]))
    restored.load_state_dict(saved)
    for fitter in (original, restored):
        fitter.fit(obs, step_count, targets, generator=torch.Generator().manual_seed(2))
    for a, b in zip(original.net.parameters(), restored.net.parameters()):
        assert torch.equal(a, b)
