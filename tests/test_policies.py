"""GaussianMLP, its TorchRL actor, and the mjrl policy loader."""

from __future__ import annotations

import os
import pickle
import re

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from dexrl.demos.hand_dapg import load_hand_dapg_demos
from dexrl.policies import load_policy, load_task_policy, policy_record, save_policy
from dexrl.policies.gaussian_mlp import GaussianMLP, make_actor
from dexrl.policies.mjrl import load_mjrl_policy, read_mjrl_policy_arrays
from shared_data import DOOR_DEMOS, expert, needs_shared


# SOURCE.md's table: layer sizes and parameter count d (weights + biases + log_std).
POLICIES = {
    "door": ((39, 32, 32, 28), 3288),
    "hammer": ((46, 32, 32, 26), 3444),
    "pen": ((45, 64, 64, 24), 8688),
    "relocate": ((39, 32, 32, 30), 3356),
}


# ---------------------------------------------------------------- GaussianMLP


@pytest.mark.parametrize("batch", [(5,), (3, 4)])
def test_gaussian_mlp_shapes(batch):
    net = GaussianMLP(7, 3)
    loc, scale = net(torch.randn(*batch, 7))
    assert loc.shape == scale.shape == (*batch, 3)
    assert torch.allclose(scale, torch.ones_like(scale))  # init_log_std = 0


def test_gaussian_mlp_init_and_transformations():
    torch.manual_seed(0)
    net = GaussianMLP(4, 2, hidden_sizes=(8, 6), init_log_std=-0.5)
    assert [tuple(l.weight.shape) for l in net.layers] == [(8, 4), (6, 8), (2, 6)]
    assert net.layers[-1].weight.abs().max() < 0.01  # scaled by 0.01 at init
    assert torch.allclose(net.log_std, torch.full((2,), -0.5))
    obs = torch.randn(10, 4)
    loc0, _ = net(obs)
    shift, scale = torch.randn(4), torch.rand(4) + 0.5
    net.set_transformations(shift, scale, torch.tensor([1.0, -2.0]), torch.tensor([3.0, 0.5]))
    loc1, _ = net(obs * (scale + 1e-8) + shift)
    assert torch.allclose(loc1, loc0 * torch.tensor([3.0, 0.5]) + torch.tensor([1.0, -2.0]), atol=1e-5)
    with pytest.raises(ValueError, match="in_shift must have shape"):
        net.set_transformations(in_shift=torch.zeros(5))


def test_reset_parameters_draws_a_fresh_init_and_keeps_the_normalisation():
    torch.manual_seed(0)
    net = GaussianMLP(4, 2, hidden_sizes=(8,), init_log_std=-0.5)
    shift = torch.tensor([1.0, 2.0, 3.0, 4.0])
    net.set_transformations(in_shift=shift)
    first = [p.detach().clone() for p in net.parameters()]
    with torch.no_grad():
        for p in net.parameters():
            p.add_(1.0)
    net.reset_parameters()
    assert torch.equal(net.in_shift, shift)
    assert torch.allclose(net.log_std, torch.full((2,), -0.5))
    assert net.layers[-1].weight.abs().max() < 0.01  # scaled again, as at construction
    assert not torch.equal(net.layers[0].weight, first[0])  # a new draw, not the first init


def test_clamp_log_std():
    net = GaussianMLP(3, 4, min_log_std=-3.0)
    with torch.no_grad():
        net.log_std.copy_(torch.tensor([-5.0, -3.0, 0.0, 1.0]))
    net.clamp_log_std_()
    assert net.log_std.tolist() == [-3.0, -3.0, 0.0, 1.0]
    assert isinstance(net.log_std, torch.nn.Parameter) and net.log_std.requires_grad


def test_make_actor_samples_and_deterministic_mode():
    torch.manual_seed(0)
    net = GaussianMLP(6, 3, init_log_std=-1.0)
    actor = make_actor(net)
    td = TensorDict({"observation": torch.randn(5, 6)}, batch_size=[5])
    out = actor(td.clone())
    assert out["action"].shape == (5, 3)
    assert not torch.allclose(out["action"], out["loc"])  # sampled
    dist = torch.distributions.Independent(torch.distributions.Normal(out["loc"], out["scale"]), 1)
    assert torch.allclose(out["action_log_prob"], dist.log_prob(out["action"]))
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = actor(td.clone())
    assert torch.equal(out["action"], out["loc"])
    assert torch.equal(out["loc"], net(td["observation"])[0])


# ---------------------------------------------------------------- mjrl loader


@needs_shared
@pytest.mark.parametrize("task", sorted(POLICIES))
def test_released_policy_loads(task):
    sizes, d = POLICIES[task]
    net = load_mjrl_policy(expert(task), obs_dim=sizes[0], act_dim=sizes[-1])
    assert (net.obs_dim, *net.hidden_sizes, net.act_dim) == sizes
    assert [l.in_features for l in net.layers] + [net.act_dim] == list(sizes)
    assert sum(p.numel() for p in net.parameters()) == d
    assert net.min_log_std == -3.0
    assert net.log_std.min() >= -3.0  # already clamped in the file
    if task == "pen":  # no transformations: zeros and ones
        assert torch.all(net.in_shift == 0) and torch.all(net.in_scale == 1)
        assert torch.all(net.out_shift == 0) and torch.all(net.out_scale == 1)


@needs_shared
@pytest.mark.parametrize("task", sorted(POLICIES))
def test_forward_matches_numpy_formula(task):
    a = read_mjrl_policy_arrays(expert(task))
    net = load_mjrl_policy(expert(task))
    rng = np.random.default_rng(0)
    obs = a.in_shift + a.in_scale * rng.standard_normal((16, a.obs_dim))  # typical inputs
    h = (obs - a.in_shift) / (a.in_scale + 1e-8)
    h = np.tanh(h @ a.weights[0].T + a.biases[0])
    h = np.tanh(h @ a.weights[1].T + a.biases[1])
    mu = (h @ a.weights[2].T + a.biases[2]) * a.out_scale + a.out_shift
    loc, scale = net(torch.as_tensor(obs, dtype=torch.float32))
    np.testing.assert_allclose(loc.detach().numpy(), mu, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(scale.detach().numpy(), np.broadcast_to(np.exp(a.log_std), mu.shape), rtol=1e-6)


@needs_shared
def test_door_in_shift_is_demo_mean():
    demos = load_hand_dapg_demos(DOOR_DEMOS)
    obs = np.concatenate([d["observations"] for d in demos])
    net = load_mjrl_policy(expert("door"))
    assert np.allclose(net.in_shift.numpy(), obs.mean(axis=0), rtol=1e-6, atol=1e-6)


def test_not_an_mjrl_policy(tmp_path):
    bad = tmp_path / "list.pickle"
    bad.write_bytes(pickle.dumps([1, 2, 3], protocol=3))
    with pytest.raises(ValueError, match=r"list\.pickle.*not an mjrl policy"):
        load_mjrl_policy(bad)


def test_policy_loader_getattr_only_on_variable_functions(tmp_path):
    bad = tmp_path / "getattr.pickle"
    bad.write_bytes(b"cbuiltins\ngetattr\n(S'abc'\nS'upper'\ntR.")
    with pytest.raises(ValueError, match=r"getattr\.pickle: pickle calls getattr on something other than "
                                         r"torch\._C\._VariableFunctions"):
        load_mjrl_policy(bad)


@needs_shared
def test_wrong_obs_and_act_dim():
    with pytest.raises(ValueError, match=r"door-v0\.pickle.*observations of size 39.*gives 45"):
        load_mjrl_policy(expert("door"), obs_dim=45)
    with pytest.raises(ValueError, match=r"actions of size 28.*expects 24"):
        load_mjrl_policy(expert("door"), obs_dim=39, act_dim=24)


def test_a_dexrl_policy_file_with_missing_or_misfit_parts_is_refused_by_name(tmp_path):
    net = GaussianMLP(39, 28, [8])
    record = policy_record(net)
    lacking = tmp_path / "lacking.pt"
    torch.save({k: v for k, v in record.items() if k != "obs_dim"}, lacking)
    with pytest.raises(ValueError, match=r"policy file .*lacking\.pt \(dexrl-policy/1\) lacks obs_dim"):
        load_policy(lacking)
    misfit = tmp_path / "misfit.pt"
    torch.save({**record, "hidden_sizes": [16]}, misfit)
    with pytest.raises(ValueError, match=r"policy file .*misfit\.pt: its weights do not fit its sizes \(obs 39, act 28, "
                                         r"hidden \[16\]\): layers\.0\.bias \(8,\) \(expected \(16,\)\)"):
        load_policy(misfit)
    for key, value in (("obs_dim", -3), ("hidden_sizes", []), ("min_log_std", "low"), ("state_dict", 5)):
        malformed = tmp_path / f"malformed_{key}.pt"
        torch.save({**record, key: value}, malformed)
        with pytest.raises(ValueError, match=rf"malformed_{key}\.pt \(dexrl-policy/1\) has malformed {key}"):
            load_policy(malformed)
    diverged = tmp_path / "diverged.pt"  # e.g. a step that overflowed: evaluated, it would score 0 without a word
    torch.save({**record, "state_dict": {**record["state_dict"], "log_std": torch.full((28,), float("nan"))}},
               diverged)
    with pytest.raises(ValueError, match=r"policy file .*diverged\.pt has non-finite weights in log_std$"):
        load_policy(diverged)
    cut = tmp_path / "cut.pt"
    save_policy(net, cut)
    cut.write_bytes(cut.read_bytes()[:1000])
    with pytest.raises(ValueError, match=r"cut\.pt is a damaged torch file \(truncated"):
        load_policy(cut)
    huge = tmp_path / "huge.pt"  # the task's sizes are checked before a network is built
    torch.save({**record, "obs_dim": 10**12}, huge)
    with pytest.raises(ValueError, match=r"huge\.pt takes observations of size 1000000000000, the task gives 39"):
        load_policy(huge, obs_dim=39, act_dim=28)
    pen = tmp_path / "pen.pt"  # another task's policy: the task named, and the one whose sizes it has
    save_policy(GaussianMLP(45, 24, [8]), pen)
    with pytest.raises(ValueError, match=re.escape(f"policy {pen} takes observations of size 45, the task gives 39 "
                                                   "(task=door; its sizes are pen's: task=pen?)")):
        load_task_policy(pen, "door")
    module = tmp_path / "module.pt"  # the whole module pickled: not unpickled, and said so
    torch.save(net, module)
    with pytest.raises(ValueError, match=r"module\.pt holds Python objects other than tensors \(a module saved with "
                                         r"torch\.save\?\), which dexrl does not unpickle: save the policy with "
                                         r"dexrl\.policies\.save_policy$"):
        load_policy(module)
    for name, data in (("demos.hdf5", b"\x89HDF\r\n\x1a\n"), ("config.json", b'{"task": "door"}')):
        (tmp_path / name).write_bytes(data)  # not a policy file at all
        with pytest.raises(ValueError, match=rf"{re.escape(name)} is neither a dexrl policy \(a torch file\) nor an "
                                             r"mjrl policy pickle: it starts with b'"):
            load_policy(tmp_path / name)


def test_a_run_folder_stands_for_its_newest_policy(tmp_path):
    """policy.pt (the run's end), unless a checkpoint is newer: a run resumed for more iterations."""
    final, later = GaussianMLP(39, 28, [8]), GaussianMLP(39, 28, [8])
    with torch.no_grad():
        later.log_std.fill_(-1.0)
    (tmp_path / "checkpoints").mkdir()
    torch.save(policy_record(final), tmp_path / "policy.pt")
    checkpoint = tmp_path / "checkpoints" / "iter_000060.pt"
    torch.save({"policy": policy_record(later)}, checkpoint)
    os.utime(tmp_path / "policy.pt", ns=(10**18, 10**18))
    os.utime(checkpoint, ns=(10**18 + 10**9, 10**18 + 10**9))  # written a second after the end
    assert torch.equal(load_policy(tmp_path, 39, 28).log_std, later.log_std)
    os.utime(checkpoint, ns=(10**18 - 10**9, 10**18 - 10**9))  # the end's own checkpoint, before policy.pt
    assert torch.equal(load_policy(tmp_path, 39, 28).log_std, final.log_std)
