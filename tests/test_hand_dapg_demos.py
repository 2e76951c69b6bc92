"""The hand_dapg demonstration loader."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from dexrl.demos.hand_dapg import load_hand_dapg_demos
from dexrl.policies.mjrl import load_mjrl_policy
from shared_data import DOOR_DEMOS, expert, needs_shared


# From SOURCE.md.
DOOR_LENGTHS = [300, 300, 300, 300, 300, 293, 284, 265, 265, 291, 247, 236, 271,
                242, 277, 257, 260, 223, 257, 277, 288, 289, 256, 226, 225]  # fmt: skip


@needs_shared
def test_door_demos():
    demos = load_hand_dapg_demos(DOOR_DEMOS)
    assert len(demos) == 25
    assert [len(d["observations"]) for d in demos] == DOOR_LENGTHS
    lengths = [len(d["actions"]) for d in demos]  # SOURCE.md: 6,729 steps in total, min 223, max 300
    assert (sum(lengths), min(lengths), max(lengths)) == (6729, 223, 300)
    for d in demos:
        t = len(d["observations"])
        assert d["observations"].shape == (t, 39) and d["observations"].dtype == np.float64
        assert d["actions"].shape == (t, 28) and d["actions"].dtype == np.float64
        assert d["rewards"].shape == (t,)
        init = d["init_state_dict"]
        assert {k: v.shape for k, v in init.items()} == {
            "qpos": (30,), "qvel": (30,), "door_body_pos": (3,)
        }  # fmt: skip
        assert not init["qpos"].any() and not init["qvel"].any()
    returns = [d["rewards"].sum() for d in demos]
    assert 230 < min(returns) < 231 and 1496 < max(returns) < 1497


# each restricted-unpickler loader with a real file of its kind
LOADERS = [(load_hand_dapg_demos, DOOR_DEMOS), (load_mjrl_policy, expert("door"))]


@pytest.mark.parametrize("loader,_", LOADERS)
def test_missing_file(tmp_path, loader, _):
    with pytest.raises(FileNotFoundError, match="missing.pickle"):
        loader(tmp_path / "missing.pickle")


@needs_shared
@pytest.mark.parametrize("loader,real", LOADERS)
def test_truncated_file(tmp_path, loader, real):
    bad = tmp_path / "door-truncated.pickle"
    bad.write_bytes(real.read_bytes()[:1000])
    with pytest.raises(ValueError, match=r"door-truncated\.pickle: truncated or corrupt pickle "
                                         r"\(the file ends inside it\)"):
        loader(bad)


@needs_shared
def test_a_released_policy_given_as_demos_is_named_a_policy():
    with pytest.raises(ValueError, match=r"door-v0\.pickle is an mjrl pickle \(mjrl\.policies\.gaussian_mlp\.MLP\), "
                                         r"not demonstrations: a policy goes to policy="):
        load_hand_dapg_demos(expert("door"))


def test_empty_demo_file(tmp_path):
    bad = tmp_path / "empty.pickle"
    bad.write_bytes(b"")
    with pytest.raises(ValueError, match=r"empty\.pickle.*empty"):
        load_hand_dapg_demos(bad)


@pytest.mark.parametrize("loader", [load_hand_dapg_demos, load_mjrl_policy])
def test_disallowed_global_is_not_executed(tmp_path, loader):
    """Both restricted unpicklers refuse a global outside their allowlist before calling it."""
    marker = tmp_path / "pwned"
    bad = tmp_path / "evil.pickle"
    bad.write_bytes(b"cos\nsystem\n(S'touch " + str(marker).encode() + b"'\ntR.")
    with pytest.raises(ValueError, match=r"evil\.pickle.*refusing to load global os\.system"):
        loader(bad)
    assert not marker.exists()


def test_pickled_function_reference_is_refused(tmp_path):
    bad = tmp_path / "func.pickle"
    bad.write_bytes(pickle.dumps([{"observations": os.system}], protocol=3))
    with pytest.raises(ValueError, match=r"func\.pickle.*refusing to load global (os|posix|nt)\.system"):
        load_hand_dapg_demos(bad)


def test_a_pickle_cannot_set_state_on_what_it_may_use(tmp_path):
    """BUILD on an allowed function (here, to change its defaults for the rest of the process) is refused."""
    from dexrl.policies import mjrl

    bad = tmp_path / "build.pickle"
    bad.write_bytes(b"ctorch._utils\n_rebuild_parameter\n(N}(S'__defaults__'\n(I1\nI2\nI3\ntutb.")
    with pytest.raises(ValueError, match=r"build\.pickle.*refusing to set the state of function"):
        load_mjrl_policy(bad)
    assert mjrl._rebuild_parameter.__defaults__ is None


def test_a_dtype_with_fields_is_refused(tmp_path):
    """Structured dtypes carry field offsets that a crafted file could point anywhere; demos need none."""
    bad = tmp_path / "fields.pickle"
    bad.write_bytes(pickle.dumps([{"observations": np.zeros(3, dtype=[("a", "f8")])}], protocol=3))
    with pytest.raises(ValueError, match=r"fields\.pickle.*refusing a dtype with fields or subarrays"):
        load_hand_dapg_demos(bad)


class _Reduced:
    """Pickles as func(*args), with BUILD state if given: how a crafted file calls what it may use."""

    def __init__(self, func, args, state=None):
        self.reduced = (func, args) if state is None else (func, args, state)

    def __reduce__(self):
        return self.reduced


def _pointer_arrays(target) -> dict:
    """Arrays whose one item would be read from the file's bytes as a pointer (here to target, so that a
    loader that let them through would hold target rather than crash): numpy's own globals alone."""
    from numpy._core.multiarray import _reconstruct

    address = id(target).to_bytes(8, "little")
    no_pointer_flags = _Reduced(np.dtype, ("O8", False, True), (3, "|", None, None, None, -1, -1, 0))
    return {"ndarray called on bytes": _Reduced(np.ndarray, ((1,), "O", address)),
            "an object dtype's pickle flags cleared": _Reduced(_reconstruct, (np.ndarray, (0,), b"b"),
                                                               (1, (1,), no_pointer_flags, False, address)),
            "object array": _Reduced(_reconstruct, (np.ndarray, (0,), b"b"),
                                     (1, (1,), np.dtype(object), False, [target])),
            "object array, its state a list": _Reduced(_reconstruct, (np.ndarray, (0,), b"b"),
                                                       [1, (1,), np.dtype(object), False, [target]]),
            "object dtype given no state": _Reduced(
                _reconstruct, (np.ndarray, (0,), b"b"), (1, (1,), _Reduced(np.dtype, ("O8", False, True)), False, [target])),
            "float dtype given pointer flags": _Reduced(
                np.dtype, ("f8", False, True), (3, "<", None, None, None, -1, -1, np.dtype(object).flags))}


def _pointer_opcodes(target) -> dict:
    """The same through the opcodes that call a class without REDUCE (OBJ, INST), and a dtype given its
    state twice (a second BUILD could resize one that an array already uses)."""
    address = id(target).to_bytes(8, "little")
    args = b"K\x01\x85U\x01OC\x08" + address  # (1,), 'O', the address as bytes
    f8_state = b"(K\x03X\x01\x00\x00\x00<NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00t"
    return {"OBJ": b"\x80\x02(cnumpy\nndarray\n" + args + b"o.",
            "INST": b"\x80\x02(" + args + b"inumpy\nndarray\n.",
            "dtype built twice": b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00f8\x89\x88\x87Rq\x01" + f8_state
                                 + b"bh\x01" + f8_state + b"b\x86.",
            "void dtype": b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00V8\x89\x88\x87R"
                          b"(K\x03X\x01\x00\x00\x00|NNNK\x08K\x01K\x00tb."}


@pytest.mark.parametrize("loader", [load_hand_dapg_demos, load_mjrl_policy])
@pytest.mark.parametrize("how", list(_pointer_arrays(None)))
def test_an_array_cannot_take_pointers_from_the_file(tmp_path, loader, how):
    target = ["what the pointer would reach"]
    bad = tmp_path / "pointer.pickle"
    bad.write_bytes(pickle.dumps([{"observations": _pointer_arrays(target)[how]}], protocol=3))
    with pytest.raises(ValueError, match=r"pointer\.pickle.*refusing (to call numpy\.ndarray|a dtype of kind 'O'|"
                                         r"an array of Python objects|a dtype whose flags or size)"):
        loader(bad)


@pytest.mark.parametrize("how", list(_pointer_opcodes(None)))
def test_no_other_opcode_makes_an_array_take_pointers_or_a_dtype_change_size(tmp_path, how):
    target = ["what the pointer would reach"]
    bad = tmp_path / "opcodes.pickle"
    bad.write_bytes(_pointer_opcodes(target)[how])
    with pytest.raises(ValueError, match=r"opcodes\.pickle.*refusing (to call numpy\.ndarray|to set a dtype's state "
                                         r"twice|a dtype of kind 'V')"):
        load_hand_dapg_demos(bad)


def _demo(obs=(3, 2), act=(3, 1), rew=(3,), init=None) -> dict:
    return {"observations": np.zeros(obs), "actions": np.zeros(act), "rewards": np.zeros(rew),
            "init_state_dict": {"qpos": np.zeros(5)} if init is None else init}


@pytest.mark.parametrize(
    "obj, match",
    [
        ({"observations": 1}, r"a non-empty list of trajectories, found dict"),
        ([], r"a non-empty list of trajectories, found list"),
        ([[1, 2]], r"demo 0 to be a dict, found list"),
        ([{"observations": np.zeros((3, 2))}],
         r"demo 0 to have keys \['actions', 'init_state_dict', 'rewards'\] as well, found \['observations'\]"),
        ([_demo(obs=(3,))], r"demo 0: 2-d numeric observations and actions, found observations \(3,\) float64"),
        ([_demo(act=(2, 1))], r"demo 0: non-empty observations, actions and rewards of the same length, found "
                              r"observations \(3, 2\) float64, actions \(2, 1\) float64, rewards \(3,\) float64"),
        ([_demo(), _demo(obs=(3, 4))], r"demo 1: obs/act sizes 2/1 like demo 0, found 4/1"),
        ([_demo(init={"qpos": [0.0]})],
         r"demo 0: init_state_dict to be a dict of numpy arrays, found \{'qpos': 'list'\}"),
    ],
)  # fmt: skip
def test_wrong_structure(tmp_path, obj, match):
    bad = tmp_path / "wrong.pickle"
    bad.write_bytes(pickle.dumps(obj, protocol=3))
    with pytest.raises(ValueError, match=rf"wrong\.pickle: not a hand_dapg demo pickle: expected {match}"):
        load_hand_dapg_demos(bad)


def test_roundtrip_of_valid_structure(tmp_path):
    rng = np.random.default_rng(0)
    trajs = [{"observations": rng.normal(size=(4, 3)), "actions": rng.normal(size=(4, 2)),
              "rewards": rng.normal(size=4), "init_state_dict": {"qpos": rng.normal(size=5)}} for _ in range(2)]
    path = tmp_path / "ok.pickle"
    path.write_bytes(pickle.dumps(trajs, protocol=3))
    demos = load_hand_dapg_demos(path)
    assert len(demos) == 2
    for demo, traj in zip(demos, trajs):  # every array as written, in order, as float64
        for key in ("observations", "actions", "rewards"):
            assert np.array_equal(demo[key], traj[key]) and demo[key].dtype == np.float64, key
        assert demo["init_state_dict"].keys() == {"qpos"}
        assert np.array_equal(demo["init_state_dict"]["qpos"], traj["init_state_dict"]["qpos"])
