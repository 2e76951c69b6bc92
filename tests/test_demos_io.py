"""Demo files: dexrl HDF5 round trip, Minari datasets, refusals, expert generation and its CLI."""

from __future__ import annotations

import json
import logging
import os
import re
import subprocess
import sys
import types
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from commands import demos_cli
from shared_data import DOOR_DEMOS, expert, needs_shared

from dexrl.demos.generate import generate_file
from dexrl.config import GenerateConfig, TaskConfig
from dexrl.demos import (
    DatasetNotFoundError,
    check_replayable,
    demo_file_attrs,
    demos_fingerprint,
    find_minari_dataset,
    load_demos,
    read_hdf5_episodes,
    save_demos,
)
from dexrl.demos.generate import GenerationFailed, generate, noise_generator
from dexrl.demos.replay import replay_demos
from dexrl.envs import TASKS, make_env
from dexrl.envs.model import load_model
from dexrl.policies import DeterministicMLP, GaussianMLP, load_policy

DOOR = TASKS["door"]


def fake_demo(rng, t, task=DOOR, final=True, flags=True):
    d = {"observations": rng.normal(size=(t, task.obs_dim)), "actions": rng.uniform(-1.3, 1.3, (t, task.act_dim)),
         "rewards": rng.normal(size=t),
         "init_state_dict": {"qpos": rng.normal(size=30), "qvel": rng.normal(size=30),
                             "door_body_pos": rng.normal(size=3)}}
    if final:
        d["final_observation"] = rng.normal(size=task.obs_dim)
    if flags:
        d["terminations"] = np.zeros(t, bool)
        d["truncations"] = np.arange(t) == t - 1
    return d


def assert_same(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        if k == "init_state_dict":
            assert a[k].keys() == b[k].keys()
            for s in a[k]:
                assert np.array_equal(a[k][s], b[k][s]) and b[k][s].dtype == np.float64
        else:
            assert np.array_equal(a[k], b[k]), k
            assert np.asarray(a[k]).dtype == np.asarray(b[k]).dtype, k


# -- dexrl files ----------------------------------------------------------------
def test_save_load_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    demos = [fake_demo(rng, t) for t in (5, 1, 12)]
    path = save_demos(tmp_path / "sub" / "door.hdf5", demos, "door", metadata={"noise": 0.1, "note": [1, 2]})
    back = read_hdf5_episodes(path)
    assert len(back) == 3
    for a, b in zip(demos, back):
        assert_same(a, b)
    attrs = demo_file_attrs(path)
    assert attrs["format"] == "dexrl-demos" and attrs["format_version"] == 1 and attrs["task"] == "door"
    assert (attrs["obs_dim"], attrs["act_dim"], attrs["total_steps"], attrs["total_episodes"]) == (39, 28, 18, 3)
    assert attrs["noise"] == 0.1 and attrs["note"] == "[1, 2]"
    # the Minari layout, as another tool reads it
    with h5py.File(path) as f:
        ep = f["episode_0"]
        assert ep["observations"].shape == (6, 39) and ep["actions"].shape == (5, 28)
        assert np.array_equal(ep["observations"][5], demos[0]["final_observation"])
        assert ep["infos/qpos"].shape == (1, 30) and ep.attrs["total_steps"] == 5
    assert [len(d["actions"]) for d in load_demos(path, "door")] == [5, 1, 12]


def test_demos_made_with_a_scaled_object_warn_when_used_with_another(tmp_path, caplog):
    """dexrl-demos generate records the object's scales: a replay or training outside them is told so."""
    path = save_demos(tmp_path / "door.hdf5", [fake_demo(np.random.default_rng(0), 5)], "door",
                      metadata={"mass_scale": 3.0, "size_scale": 1.0})
    for scales, warned in ((dict(), True), (dict(mass_scale=3.0), False), (dict(mass_scale=[2.0, 4.0]), False),
                           (dict(mass_scale=[0.5, 2.0]), True)):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="dexrl"):
            load_demos(path, "door", **scales)
        expected = (f"demo file {path} was recorded with mass_scale=3.0, used here with "
                    f"mass_scale={scales.get('mass_scale', 1.0)}: its states and returns are another object's")
        assert [r.getMessage() for r in caplog.records] == ([expected] if warned else []), scales


def test_demo_without_final_observation_or_flags(tmp_path):
    rng = np.random.default_rng(1)
    demo = fake_demo(rng, 4, final=False, flags=False)
    (back,) = read_hdf5_episodes(save_demos(tmp_path / "d.h5", [demo], "door"))
    assert "final_observation" not in back  # the repeated last row is not passed off as a real observation
    assert np.array_equal(back["observations"], demo["observations"])
    assert not back["terminations"].any() and back["truncations"].tolist() == [False, False, False, True]


def test_demos_whose_flags_or_final_observation_do_not_fit_are_not_written(tmp_path):
    rng = np.random.default_rng(1)
    for key, value, message in [
        ("terminations", np.array(False), r"demo 0: terminations and truncations must have shape \(4,\); "
                                          r"got \(\)$"),
        ("truncations", np.zeros(3, bool), r"demo 0: terminations and truncations must have shape \(4,\); "
                                           r"got \(4,\) and \(3,\)"),
        ("final_observation", np.zeros(38), r"demo 0: expected a final_observation of size 39; got shape \(38,\)"),
    ]:
        demo = {**fake_demo(rng, 4, final=False, flags=False), key: value}
        with pytest.raises(ValueError, match=message):
            save_demos(tmp_path / "d.h5", [demo], "door")
    assert not (tmp_path / "d.h5").exists()


@needs_shared
def test_hand_dapg_demos_through_hdf5(tmp_path):
    demos = load_demos(DOOR_DEMOS, "door")
    path = save_demos(tmp_path / "door-human.hdf5", demos, "door")
    back = load_demos(path, "door")
    assert len(back) == 25
    for a, b in zip(demos, back):
        for k in ("observations", "actions", "rewards"):
            assert np.array_equal(a[k], b[k])
        assert all(np.array_equal(a["init_state_dict"][k], b["init_state_dict"][k]) for k in a["init_state_dict"])


@needs_shared
def test_wrong_sizes_are_refused(tmp_path):
    path = save_demos(tmp_path / "door.hdf5", load_demos(DOOR_DEMOS, "door")[:2], "door")
    with pytest.raises(ValueError, match=r"door\.hdf5 was recorded for task door \(observations of size 39, "
                                         r"actions of size 28\); task hammer expects 46 and 26"):
        load_demos(path, "hammer")


def test_corrupt_hdf5_is_refused_naming_the_file(tmp_path):
    rng = np.random.default_rng(2)
    good = save_demos(tmp_path / "good.hdf5", [fake_demo(rng, 50)], "door").read_bytes()
    junk = tmp_path / "junk.hdf5"
    junk.write_bytes(b"this is not hdf5" * 100)
    truncated = tmp_path / "truncated.hdf5"
    truncated.write_bytes(good[: len(good) // 2])
    for bad in (junk, truncated):
        with pytest.raises(ValueError, match=rf"{bad.name}.*(not a readable HDF5|damaged)") as info:
            load_demos(bad, "door")
        assert "\n" not in str(info.value)


def test_a_dangling_link_or_an_unreadable_attribute_is_no_traceback(tmp_path, monkeypatch):
    rng = np.random.default_rng(2)
    demo = fake_demo(rng, 50)
    path = save_demos(tmp_path / "linked.hdf5", [demo], "door")
    with h5py.File(path, "a") as f:
        f["episode_0/infos/elsewhere"] = h5py.SoftLink("/nowhere")
    (back,) = load_demos(path, "door")  # the link is no state array: skipped
    assert back["init_state_dict"].keys() == demo["init_state_dict"].keys()

    def unreadable(self):
        raise OSError("Can't synchronously read data (wrong B-tree signature)")

    monkeypatch.setattr(h5py.AttributeManager, "items", unreadable)
    for read in (lambda: load_demos(path, "door"), lambda: demo_file_attrs(path)):
        with pytest.raises(ValueError, match=r"demo file .*linked\.hdf5 is damaged: Can't synchronously read data"):
            read()


def test_initial_states_must_be_numbers_and_alike_in_every_demo(tmp_path):
    """A replay stacks the demos' states key by key: a demo that lacks one, or holds text, is refused on load."""
    import pickle

    rng = np.random.default_rng(4)
    demos = [fake_demo(rng, 20, final=False, flags=False) for _ in range(3)]
    del demos[2]["init_state_dict"]["door_body_pos"]
    path = tmp_path / "unlike.pickle"
    path.write_bytes(pickle.dumps(demos, protocol=3))
    with pytest.raises(ValueError, match=r"unlike\.pickle \(demo 2\): its initial state holds qpos \(30,\), "
                                         r"qvel \(30,\), demo 0's door_body_pos \(3,\), qpos \(30,\), qvel \(30,\); "
                                         r"every demo must record the same state arrays"):
        load_demos(path, "door")
    demos = [fake_demo(rng, 20, final=False, flags=False) for _ in range(2)]
    demos[1]["init_state_dict"]["qpos"] = np.array(["a"] * 30)
    path = tmp_path / "text.pickle"
    path.write_bytes(pickle.dumps(demos, protocol=3))
    with pytest.raises(ValueError, match=r"text\.pickle \(demo 1\): its initial state's qpos is not numeric"):
        load_demos(path, "door")


def test_non_finite_demo_values_are_refused_naming_the_demo_and_step(tmp_path):
    rng = np.random.default_rng(3)
    demos = [fake_demo(rng, 50), fake_demo(rng, 40)]
    demos[1]["actions"][7, 3] = np.nan
    demos[1]["actions"][9, 0] = np.inf
    path = save_demos(tmp_path / "nan.hdf5", demos, "door")
    with pytest.raises(ValueError, match=r"nan\.hdf5 \(demo 1\) holds non-finite actions at 2 step\(s\), "
                                         r"the first at step 7$"):
        load_demos(path, "door")
    demos[1]["actions"][:] = 0.0
    demos[0]["rewards"][4] = np.nan
    path = save_demos(tmp_path / "nan_reward.hdf5", demos, "door")
    with pytest.raises(ValueError, match=r"nan_reward\.hdf5 \(demo 0\) holds non-finite rewards at 1 step\(s\), "
                                         r"the first at step 4$"):
        load_demos(path, "door")
    demos[0]["rewards"][4] = 0.0
    demos[1]["final_observation"][2] = np.inf
    path = save_demos(tmp_path / "nan_final.hdf5", demos, "door")
    with pytest.raises(ValueError, match=r"nan_final\.hdf5 \(demo 1\) holds a non-finite final observation$"):
        load_demos(path, "door")


def test_empty_and_missing_are_refused(tmp_path):
    empty = tmp_path / "empty.hdf5"
    with h5py.File(empty, "w") as f:
        f.attrs["task"] = "door"
    with pytest.raises(ValueError, match=r"empty\.hdf5 holds no episodes"):
        load_demos(empty, "door")
    with pytest.raises(FileNotFoundError, match=r"nope\.hdf5 does not exist"):
        load_demos(tmp_path / "nope.hdf5", "door")
    other = tmp_path / "demos.txt"
    other.write_text("x")
    with pytest.raises(ValueError, match=r"demos\.txt: unknown kind"):
        load_demos(other, "door")
    with pytest.raises(ValueError, match=r"no demos to write to .*none\.hdf5"):
        save_demos(tmp_path / "none.hdf5", [], "door")


def test_episode_layout_is_checked(tmp_path):
    path = tmp_path / "bad.hdf5"
    with h5py.File(path, "w") as f:
        g = f.create_group("episode_0")
        g["observations"] = np.zeros((4, 39))
        g["actions"] = np.zeros((5, 28))
        g["rewards"] = np.zeros(5)
    with pytest.raises(ValueError, match=r"bad\.hdf5, episode_0: expected 6 observations"):
        load_demos(path, "door")


# -- Minari datasets ------------------------------------------------------------
def make_minari(root, dataset_id, episodes, per_step_state=True):
    """A small dataset as Minari lays it out (infos per step, T+1 rows; final observation kept)."""
    data = root / dataset_id / "data"
    data.mkdir(parents=True)
    (data / "metadata.json").write_text(json.dumps({"dataset_id": dataset_id, "data_format": "hdf5"}))
    with h5py.File(data / "main_data.hdf5", "w") as f:
        for i, e in enumerate(episodes):
            g = f.create_group(f"episode_{i}")
            g.attrs["id"], g.attrs["total_steps"] = i, len(e["actions"])
            g["observations"] = e["obs"].astype(np.float64)
            g["actions"] = e["actions"].astype(np.float32)
            g["rewards"] = e["rewards"]
            g["terminations"] = np.zeros(len(e["actions"]), bool)
            g["truncations"] = np.arange(len(e["actions"])) == len(e["actions"]) - 1
            infos = g.create_group("infos")
            infos["success"] = np.zeros(len(e["obs"]), bool)
            if per_step_state:
                for k, v in e["states"].items():
                    infos[k] = v
    return data / "main_data.hdf5"


def minari_episode(rng, t):
    return {"obs": rng.normal(size=(t + 1, 39)), "actions": rng.uniform(-1, 1, (t, 28)).astype(np.float32),
            "rewards": rng.normal(size=t),
            "states": {"qpos": rng.normal(size=(t + 1, 30)), "qvel": rng.normal(size=(t + 1, 30)),
                       "door_body_pos": rng.normal(size=(t + 1, 3))}}


def test_minari_reader(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    eps = [minari_episode(rng, t) for t in (7, 3)]
    file = make_minari(tmp_path / "data", "D4RL/door/human-v2", eps)
    monkeypatch.setenv("DEXRL_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "elsewhere"))
    assert find_minari_dataset("D4RL/door/human-v2") == file
    for demos in (load_demos("D4RL/door/human-v2", "door"), read_hdf5_episodes(file),
                  load_demos(file, "door"), load_demos(tmp_path / "data" / "D4RL/door/human-v2", "door")):
        assert len(demos) == 2
        for d, e in zip(demos, eps):
            assert np.array_equal(d["observations"], e["obs"][:-1]) and d["observations"].dtype == np.float64
            assert np.array_equal(d["final_observation"], e["obs"][-1])
            assert np.array_equal(d["actions"], e["actions"].astype(np.float64))
            assert np.array_equal(d["rewards"], e["rewards"])
            assert d["truncations"][-1] and not d["terminations"].any()
            assert {k: v.tolist() for k, v in d["init_state_dict"].items() if k != "success"} == {
                k: v[0].tolist() for k, v in e["states"].items()}
    assert set(load_demos("D4RL/door/human-v2", "door")[0]["init_state_dict"]) == {"qpos", "qvel", "door_body_pos"}
    with pytest.raises(ValueError, match=r"main_data\.hdf5 has observations of size 39 and actions of size 28; "
                                         r"task hammer expects 46 and 26"):
        load_demos("D4RL/door/human-v2", "hammer")


def test_demos_of_another_tasks_sizes_are_not_written(tmp_path):
    hammer_sized = {"observations": np.zeros((3, 46)), "actions": np.zeros((3, 26)), "rewards": np.zeros(3)}
    with pytest.raises(ValueError, match=re.escape("demo 0: expected observations (T, 39), actions (T, 28) and "
                                                   "rewards (T,) with T >= 1; got (3, 46), (3, 26), (3,)")):
        save_demos(tmp_path / "d.hdf5", [hammer_sized], "door")
    assert not list(tmp_path.iterdir())


def test_a_folder_or_a_name_that_is_no_dataset_is_refused(tmp_path):
    with pytest.raises(ValueError, match=re.escape(f"demo source {tmp_path} is a folder without data/main_data.hdf5 "
                                                   "(not a Minari dataset)")):
        load_demos(tmp_path, "door")
    with pytest.raises(ValueError, match="'door' is not a Minari dataset id"):
        find_minari_dataset("door")


def test_minari_dataset_without_state_cannot_be_replayed(tmp_path, monkeypatch):
    rng = np.random.default_rng(4)
    make_minari(tmp_path, "D4RL/door/expert-v2", [minari_episode(rng, 3)], per_step_state=False)
    monkeypatch.setenv("DEXRL_DATA_DIR", str(tmp_path))
    demos = load_demos("D4RL/door/expert-v2", "door")
    assert demos[0]["init_state_dict"] is None
    with pytest.raises(ValueError, match=r"cannot replay D4RL/door/expert-v2: 1 of 1 demos .* no whole initial state "
                                         r"for door \(demo 0 lacks qpos, qvel, door_body_pos; expected qpos, qvel, "
                                         r"door_body_pos in infos or init_state_dict\)"):
        check_replayable(demos, "D4RL/door/expert-v2", "door")


def test_a_state_without_the_tasks_fields_cannot_be_replayed():
    """The released env's set_env_state needs door_body_pos too: without it the door would sit wherever."""
    demos = [{"init_state_dict": {"qpos": np.zeros(30), "qvel": np.zeros(30), "door_body_pos": np.zeros(3)}},
             {"init_state_dict": {"qpos": np.zeros(30), "qvel": np.zeros(30)}}]
    check_replayable(demos[:1], "door.pickle", "door")
    with pytest.raises(ValueError, match=r"cannot replay door.pickle: 1 of 2 demos \(first: demo 1\) .* "
                                         r"\(demo 1 lacks door_body_pos; expected qpos, qvel, door_body_pos"):
        check_replayable(demos, "door.pickle", "door")


@pytest.mark.parametrize("minari_module", ["missing", "offline"])
def test_missing_dataset_fails_clearly(tmp_path, monkeypatch, minari_module):
    monkeypatch.setenv("DEXRL_DATA_DIR", str(tmp_path / "dexrl"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    calls = []
    if minari_module == "missing":
        monkeypatch.setitem(sys.modules, "minari", None)  # import minari raises ImportError
    else:
        def download_dataset(dataset_id, force_download=False):
            calls.append(dataset_id)
            raise ConnectionError("Failed to resolve 'huggingface.co'")

        monkeypatch.setitem(sys.modules, "minari", types.SimpleNamespace(download_dataset=download_dataset))
    with pytest.raises(DatasetNotFoundError) as info:
        load_demos("D4RL/hammer/human-v2", "hammer")
    message = str(info.value)
    assert "\n" not in message
    assert "Minari dataset D4RL/hammer/human-v2 not found" in message
    for root in ("dexrl", "minari", "home/.minari/datasets"):
        assert str(tmp_path / root / "D4RL/hammer/human-v2/data/main_data.hdf5") in message
    assert "pip install" in message and "minari download D4RL/hammer/human-v2" in message
    assert "DEXRL_DATA_DIR" in message
    if minari_module == "missing":
        assert "not installed" in message
    else:
        assert calls == ["D4RL/hammer/human-v2"] and "ConnectionError: Failed to resolve" in message


def test_minari_download_then_found(tmp_path, monkeypatch):
    rng = np.random.default_rng(5)
    monkeypatch.delenv("DEXRL_DATA_DIR", raising=False)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))  # not a real ~/.minari with the dataset already

    def download_dataset(dataset_id, force_download=False):
        make_minari(tmp_path, dataset_id, [minari_episode(rng, 2)])

    monkeypatch.setitem(sys.modules, "minari", types.SimpleNamespace(download_dataset=download_dataset))
    assert len(load_demos("D4RL/door/human-v2", "door")) == 1


# -- expert demonstrations ------------------------------------------------------
def hammer_half_ranges() -> np.ndarray:
    """Hammer's actuator half-ranges (rad; 0.26 to 1.0), from the model's ctrlrange."""
    lo, hi = load_model("hammer").actuator_ctrlrange.T
    return (hi - lo) / 2


@needs_shared
def test_generate_noise_in_action_units_and_bad_units():
    """noise_units="action": U[-0.1, 0.1] on the normalized action itself; "actuator": the same draws divided by
    each actuator's half-range. Both are the noise generator's draws, in order (one simulation here)."""
    net = load_policy(expert("hammer"), 46, 26)
    for units, per_unit in (("action", 1.0), ("actuator", 1.0 / hammer_half_ranges())):
        result = generate("hammer", net, episodes=1, noise=0.1, seed=0, noise_units=units, num_envs=1)
        demo = result.demos[0]
        noise = noise_generator(0, 1)
        noise.random((result.attempted - 1) * 200 * 26)  # the failed episodes' draws (hammer: 200 steps each)
        with torch.no_grad():
            mean = net(torch.as_tensor(demo["observations"][:1], dtype=torch.float32))[0].double().numpy()[0]
        np.testing.assert_allclose(demo["actions"][0] - mean, noise.uniform(-0.1, 0.1, 26) * per_unit, atol=1e-6)
    with pytest.raises(ValueError, match="noise_units must be actuator or action, got 'rad'"):
        generate("hammer", net, episodes=1, noise_units="rad")
    with pytest.raises(ValueError, match=r"policy DeterministicMLP \(given to generate\) takes observations of size "
                                         r"39, the task gives 46"):
        generate("hammer", DeterministicMLP(39, 28, [8]), episodes=1)  # a DDPG policy, checked like any other


@needs_shared
def test_generate_hammer_expert_demos_replay_exactly(tmp_path):
    net = load_policy(expert("hammer"), 46, 26)
    result = generate("hammer", net, episodes=3, noise=0.1, seed=0)
    demos = result.demos
    assert len(demos) == 3 and result.attempted >= 3
    for d in demos:
        assert len(d["actions"]) == len(d["observations"]) == len(d["rewards"]) == 200
        assert d["truncations"][-1] and not d["terminations"].any()
        assert set(d["init_state_dict"]) == {"qpos", "qvel", "board_pos"}
        with torch.no_grad():
            mean = net(torch.as_tensor(d["observations"], dtype=torch.float32))[0].double().numpy()
        # the paper's noise: U[-0.1, 0.1] in each actuator's units (rad), i.e. 0.1 / half-range normalized
        gap = np.abs(d["actions"] - mean) * hammer_half_ranges()
        assert (gap.max(0) <= 0.1 + 1e-5).all() and (gap.max(0) > 0.08).all()  # there on every actuator, bounded
    boards = np.array([d["init_state_dict"]["board_pos"][2] for d in demos])
    assert len(set(boards)) == 3 and ((0.1 <= boards) & (boards <= 0.25)).all()  # fresh reset draws
    replay = replay_demos("hammer", demos)
    assert np.abs(replay.ratios - 1).max() <= 1e-6
    assert np.array_equal(replay_demos("hammer", demos, threads=1).replayed, replay.replayed)  # on any threads
    later = replay_demos("hammer", demos, skip=50, threads=1)  # both returns from step 50 on
    assert np.array_equal(later.recorded, [d["rewards"][50:].sum() for d in demos])
    assert np.allclose(later.replayed, later.recorded, rtol=1e-6) and (abs(later.replayed - replay.replayed) > 1).all()
    heavy = replay_demos("hammer", demos, mass_scale=4.0)  # the same actions swing a heavier hammer
    assert np.abs(heavy.replayed - replay.replayed).min() > 1e-3
    # all successful: re-run from the recorded states in a fresh env, read success at the end
    env = make_env("hammer", num_envs=3, seed=123)
    env.reset()
    init = [d["init_state_dict"] for d in demos]
    td = env.reset_to_state(np.stack([s["qpos"] for s in init]), np.stack([s["qvel"] for s in init]),
                            board_pos=np.stack([s["board_pos"] for s in init]))
    for t in range(200):
        action = torch.as_tensor(np.stack([d["actions"][t] for d in demos]), dtype=torch.float32)
        td = env.step(td.set("action", action))["next"]
    assert td["success"].all() and td["truncated"].all()
    path = save_demos(tmp_path / "hammer.hdf5", demos, "hammer")
    for a, b in zip(demos, load_demos(path, "hammer")):
        assert_same(a, b)
    with pytest.raises(ValueError, match=r"hammer\.hdf5 was recorded for task hammer \(observations of size 46"):
        load_demos(path, "door")
    again = generate("hammer", net, episodes=3, noise=0.1, seed=0, threads=1)
    assert np.array_equal(again.demos[2]["actions"], demos[2]["actions"])  # a seed fixes the demos, on any threads


def test_the_action_noise_is_drawn_apart_from_every_simulations_resets():
    """The noise's generator is none of the env's per-simulation ones (it once was simulation 0's, so the first
    noise values repeated that simulation's reset draws)."""
    env = make_env("hammer", num_envs=4, seed=7)
    resets = [r["state"] for r in env.rng_state()]
    assert len({str(r) for r in resets}) == 4
    assert noise_generator(7, 4).bit_generator.state["state"] not in resets
    assert noise_generator(7, 4).random(3).tolist() == noise_generator(7, 4).random(3).tolist()  # seeded


def test_recorded_states_are_what_reset_to_state_starts_from():
    env = make_env("relocate", num_envs=3, seed=2)
    start = env.reset()
    states = env.recorded_states()
    assert set(states[0]) == {"qpos", "qvel", "obj_pos", "target_pos"}
    action = torch.linspace(-0.5, 0.5, 90).reshape(3, 30)
    first = env.step(start.set("action", action))["next"]["observation"]
    other = make_env("relocate", num_envs=3, seed=99)
    assert not np.allclose(other.reset()["observation"], start["observation"])
    td = other.reset_to_state(np.stack([s["qpos"] for s in states]), np.stack([s["qvel"] for s in states]),
                              **{k: np.stack([s[k] for s in states]) for k in ("obj_pos", "target_pos")})
    np.testing.assert_array_equal(td["observation"], start["observation"])
    np.testing.assert_array_equal(other.step(td.set("action", action))["next"]["observation"], first)


def test_policy_that_never_succeeds_is_refused():
    net = GaussianMLP(46, 26)  # untrained: never hammers the nail in
    with pytest.raises(GenerationFailed, match=r"succeeded on 0 of 4 hammer episodes .*needed 2"):
        generate("hammer", net, episodes=2, noise=0.1, seed=0, max_attempts=4)
    with pytest.raises(ValueError, match=r"GaussianMLP \(given to generate\) takes observations of size 46, the "
                                         r"task gives 39"):
        generate("door", net, episodes=1)


@needs_shared
def test_generate_cli_writes_a_file_load_demos_reads(tmp_path, caplog):
    p = demos_cli("generate", "task=hammer", f"policy={expert('hammer')}", "episodes=2", "noise=0.1", "seed=1",
             cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert lines[-1].startswith("path=") and lines[-2] == "success_rate=1.0000"
    path = lines[-1].split("=", 1)[1]
    (written,) = tmp_path.glob("outputs/demos/generate/hammer/*/hammer-expert-v0.hdf5")
    assert written.resolve() == Path(path)
    demos = load_demos(path, "hammer")
    assert len(demos) == 2 and all(len(d["actions"]) == 200 for d in demos)
    assert float(lines[-3].split("=")[1]) == pytest.approx(np.mean([d["rewards"].sum() for d in demos]), abs=0.01)
    attrs = demo_file_attrs(path)
    assert attrs["noise"] == 0.1 and attrs["seed"] == 1 and attrs["policy"] == str(expert("hammer"))
    # the replay tool accepts it, and the returns match
    r = demos_cli("replay", "task=hammer", f"path={path}", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "median_ratio=1.0000"
    # an explicit out= (in process: no second start-up), and a clear error for a policy of the wrong task
    out = tmp_path / "mine" / "h.hdf5"
    config = GenerateConfig(task=TaskConfig("hammer"), policy=str(expert("hammer")), episodes=1, seed=2, out=str(out))
    assert generate_file(config, tmp_path / "unused")[0] == out and len(load_demos(out, "hammer")) == 1
    with caplog.at_level(logging.WARNING, logger="dexrl.demos.generate"):
        generate_file(config, tmp_path / "unused")  # made again: said, not done silently
    assert caplog.messages == [f"{out} held demos already: replaced by these 1"]
    # at a fixed scaling of the object, recorded in the file; a replay at that scaling matches, at another not
    heavy = GenerateConfig(task=TaskConfig("hammer", mass_scale=2), policy=str(expert("hammer")), episodes=1,
                           seed=2, out=str(tmp_path / "heavy.hdf5"))
    path, _ = generate_file(heavy, tmp_path / "unused")
    assert (demo_file_attrs(path)["mass_scale"], demo_file_attrs(path)["size_scale"]) == (2.0, 1.0)
    assert demo_file_attrs(out)["mass_scale"] == 1.0
    heavy_demos = load_demos(path, "hammer")
    assert np.abs(replay_demos("hammer", heavy_demos, mass_scale=2.0).ratios - 1).max() <= 1e-6
    assert np.abs(replay_demos("hammer", heavy_demos).ratios - 1).max() > 1e-4
    for task, expected in ((TaskConfig("hammer", mass_scale=[0.5, 2.0]), r"task\.mass_scale is a range \(\[0\.5, "
                                                                          r"2\.0\]\): demos are made at one fixed"),
                           (TaskConfig("door", size_scale=2.0), "task.size_scale must be 1 for door, got 2.0")):
        with pytest.raises(ValueError, match=expected):
            generate_file(GenerateConfig(task=task, policy="/nowhere.pt", out=str(tmp_path / "y.hdf5")), tmp_path)
    for key, value, expected in (("threads", -1, ">= 0 (0: all cores)"), ("torch_threads", 0, ">= 1"),
                                 ("max_attempts", -1, "0 (20 x episodes) or >= episodes (25)"),
                                 ("max_attempts", 24, "0 (20 x episodes) or >= episodes (25)"),
                                 ("episodes", 0, "an integer >= 1"),
                                 ("noise", -0.1, "a finite number >= 0"), ("noise", float("nan"), "a finite number >= 0")):
        bad = GenerateConfig(task=TaskConfig("hammer"), policy="/nowhere.pt", **{key: value})
        with pytest.raises(ValueError, match=re.escape(f"{key} must be {expected}") + f".*got {re.escape(str(value))}$"):
            generate_file(bad, tmp_path / "unused")  # refused before the policy file is looked for
    with pytest.raises(ValueError, match="policy .* takes observations of size 46, the task gives 39"):
        generate_file(GenerateConfig(task=TaskConfig("door"), policy=str(expert("hammer")), out=str(tmp_path / "x.hdf5")),
                     tmp_path)
    assert not (tmp_path / "x.hdf5").exists() and not (tmp_path / "unused").exists()
    # an out= that could not be written is refused before any rollout (the policy is not even looked for)
    (tmp_path / "a_file").write_text("")
    (tmp_path / "notes.h5").write_text("a user's notes\n")  # an .h5 that holds no demos: kept
    h5py.File(tmp_path / "other.hdf5", "w").close()  # HDF5, but not dexrl's demos
    for out, expected in ((tmp_path / "mine", r"is a folder; expected a file name such as .*mine/demos\.hdf5"),
                          (tmp_path / "notes.h5", r" exists and cannot be read as a dexrl demo file \(.*\): "
                                                  r"dexrl-demos generate replaces only the demos it wrote; remove "
                                                  r"the file or choose another out$"),
                          (tmp_path / "other.hdf5", r" exists and is not a dexrl demo file: dexrl-demos generate"),
                          (tmp_path / "d.pickle", r"expected an HDF5 file name ending in \.hdf5 or \.h5"),
                          (tmp_path / "a_file" / "d.hdf5", r"a_file is a file, not a folder to write into$"),
                          (Path("/sys/d.hdf5"), r"cannot write into /sys \((Permission denied|Operation not permitted)\)$")):
        bad = GenerateConfig(task=TaskConfig("hammer"), policy="/nowhere.pt", out=str(out))
        with pytest.raises(ValueError, match=rf"^out={re.escape(str(out))}.*{expected}"):
            generate_file(bad, tmp_path / "unused")
    assert (tmp_path / "notes.h5").read_text() == "a user's notes\n"


def test_replay_from_python_refuses_a_skip_the_cli_refuses():
    """Recorded and replayed returns would be summed over different steps: refused before any replay."""
    demos = [{"actions": np.zeros((length, 28)), "rewards": np.zeros(length)} for length in (30, 20)]
    for skip, message in ((-5, r"skip must be >= 0 \(leading steps left out of both returns\), got -5"),
                          (True, r"skip must be >= 0 .*, got True"),
                          (20, r"skip must be below the shortest demo's length, 20, got 20")):
        with pytest.raises(ValueError, match=message):
            replay_demos("door", demos, skip=skip)


def test_replay_cli_names_a_missing_dataset(tmp_path):
    env = {**os.environ, "DEXRL_DATA_DIR": str(tmp_path / "data"), "MINARI_DATASETS_PATH": str(tmp_path / "m"),
           "HOME": str(tmp_path)}
    script = ("import sys; sys.modules['minari'] = None; "  # as if minari were not installed
              "from dexrl.cli.demos import main; sys.argv[0] = 'dexrl-demos'; main()")
    p = subprocess.run([sys.executable, "-c", script,
                        "replay", "task=door", "path=D4RL/door/human-v2"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 2, p.stderr
    assert "dexrl-demos replay: error: Minari dataset D4RL/door/human-v2 not found" in p.stderr
    assert "minari download D4RL/door/human-v2" in p.stderr


@needs_shared
def test_the_demos_fingerprint_is_of_their_contents_whatever_file_holds_them(tmp_path):
    demos = load_demos(DOOR_DEMOS, "door")
    converted = load_demos(save_demos(tmp_path / "door.hdf5", demos, "door"), "door")  # + termination flags
    assert demos_fingerprint(converted) == demos_fingerprint(demos)
    nudged = [dict(d) for d in demos]
    nudged[7] = {**demos[7], "actions": demos[7]["actions"].copy()}
    nudged[7]["actions"][100, 3] += 1e-12
    moved = [dict(d) for d in demos]
    moved[0] = {**demos[0], "init_state_dict": {**demos[0]["init_state_dict"], "door_body_pos": np.zeros(3)}}
    fingerprints = {demos_fingerprint(d) for d in (demos, nudged, moved, demos[:24], demos[1:] + demos[:1])}
    assert len(fingerprints) == 5
