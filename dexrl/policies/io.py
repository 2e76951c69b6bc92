"""Policy files: dexrl's own (torch zip, weights only) and the released mjrl pickles."""

import math
import pickle
import re
import zipfile
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule

from ..envs import TASKS
from ..run_folder import CHECKPOINT_DIR, POLICY_FILE, latest_checkpoint
from .deterministic_mlp import DeterministicMLP
from .gaussian_mlp import GaussianMLP, PolicySizeMismatch, check_sizes, make_actor
from .mjrl import load_mjrl_policy

FORMAT = "dexrl-policy/1"  # a GaussianMLP
DETERMINISTIC_FORMAT = "dexrl-deterministic-policy/1"  # a DeterministicMLP (DDPG's actor)

Policy = GaussianMLP | DeterministicMLP


def policy_record(net: Policy) -> dict:
    """What a checkpoint stores to rebuild the policy: sizes and tensors only."""
    if isinstance(net, DeterministicMLP):
        return {"format": DETERMINISTIC_FORMAT, "obs_dim": net.obs_dim, "act_dim": net.act_dim,
                "hidden_sizes": list(net.hidden_sizes), "state_dict": net.state_dict()}
    return {"format": FORMAT, "obs_dim": net.obs_dim, "act_dim": net.act_dim,
            "hidden_sizes": list(net.hidden_sizes), "min_log_std": net.min_log_std,
            "state_dict": net.state_dict()}


RECORD_KEYS = {FORMAT: ("obs_dim", "act_dim", "hidden_sizes", "min_log_std", "state_dict"),
               DETERMINISTIC_FORMAT: ("obs_dim", "act_dim", "hidden_sizes", "state_dict")}


def _is_size(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 1


def policy_from_record(record: dict, path="policy", obs_dim: int | None = None, act_dim: int | None = None) -> Policy:
    """The policy a record describes, refused by name, before anything is built, if a part is malformed,
    its sizes do not fit the task (obs_dim, act_dim; None: unchecked) or its weights do not fit its sizes."""
    kind = record.get("format") if isinstance(record, dict) else None
    if kind not in RECORD_KEYS:
        raise ValueError(f"{path} is not a dexrl policy (expected format {FORMAT!r} or {DETERMINISTIC_FORMAT!r})")
    missing = [k for k in RECORD_KEYS[kind] if k not in record]
    if missing:
        raise ValueError(f"policy file {path} ({kind}) lacks {', '.join(missing)}")
    hidden = record["hidden_sizes"]
    malformed = [f"{k}={record[k]!r}" for k in ("obs_dim", "act_dim") if not _is_size(record[k])]
    if not (isinstance(hidden, (list, tuple)) and hidden and all(map(_is_size, hidden))):
        malformed.append(f"hidden_sizes={hidden!r}")
    floor = record.get("min_log_std", 0.0)
    if not (isinstance(floor, (int, float)) and math.isfinite(floor)):
        malformed.append(f"min_log_std={floor!r}")
    if not (isinstance(record["state_dict"], dict) and all(isinstance(v, torch.Tensor)
                                                           for v in record["state_dict"].values())):
        malformed.append("state_dict (expected a mapping of names to tensors)")
    if malformed:
        raise ValueError(f"policy file {path} ({kind}) has malformed {', '.join(malformed)} "
                         "(sizes: integers >= 1; hidden_sizes: a non-empty list of them; min_log_std: a finite number)")
    check_sizes(path, record["obs_dim"], record["act_dim"], obs_dim, act_dim)
    if kind == FORMAT:
        net = GaussianMLP(record["obs_dim"], record["act_dim"], hidden, min_log_std=record["min_log_std"])
    else:
        net = DeterministicMLP(record["obs_dim"], record["act_dim"], hidden)
    expected = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in record["state_dict"].items()}
    if found != expected:
        differ = [f"{k} {found.get(k, 'missing')} (expected {expected.get(k, 'none')})"
                  for k in sorted(set(found) | set(expected)) if found.get(k) != expected.get(k)]
        raise ValueError(f"policy file {path}: its weights do not fit its sizes (obs {record['obs_dim']}, act "
                         f"{record['act_dim']}, hidden {list(hidden)}): {'; '.join(differ[:3])}"
                         + (f"; and {len(differ) - 3} more" if len(differ) > 3 else ""))
    broken = [k for k, v in record["state_dict"].items() if not torch.isfinite(v).all()]
    if broken:
        raise ValueError(f"policy file {path} has non-finite weights in {', '.join(broken[:3])}"
                         + (f" and {len(broken) - 3} more" if len(broken) > 3 else ""))
    net.load_state_dict(record["state_dict"])
    return net


def policy_actor(net: Policy):
    """The TorchRL actor of a loaded policy; a deterministic policy acts the same in every exploration mode."""
    if isinstance(net, DeterministicMLP):
        return TensorDictModule(net, in_keys=["observation"], out_keys=["action"])
    return make_actor(net)


def save_policy(net: Policy, path) -> None:
    torch.save(policy_record(net), path)


def policy_file(path) -> Path:
    """The file a policy path stands for: itself, or for a dexrl run folder its policy.pt, unless a checkpoint
    is newer (the run resumed for more iterations since): the latest."""
    path = Path(path)
    return _run_folder_policy(path) if path.is_dir() else path


def _run_folder_policy(run_dir: Path) -> Path:
    final = run_dir / POLICY_FILE
    found = [p for p in (final, latest_checkpoint(run_dir / CHECKPOINT_DIR)) if p is not None and p.is_file()]
    if found:
        return max(found, key=lambda p: (p.stat().st_mtime_ns, p == final))
    raise FileNotFoundError(f"policy {run_dir} is a folder without policy.pt or checkpoints/iter_*.pt: "
                            "give a policy file, a checkpoint or a dexrl run folder")


def load_task_policy(path, task: str) -> Policy:
    """load_policy with the task's sizes; a policy of another task's sizes is refused naming that task."""
    task_cls = TASKS[task]
    try:
        return load_policy(path, task_cls.obs_dim, task_cls.act_dim)
    except PolicySizeMismatch as e:
        fits = [name for name, cls in TASKS.items() if (cls.obs_dim, cls.act_dim) == e.sizes]
        hint = f"; its sizes are {fits[0]}'s: task={fits[0]}?" if fits else ""
        raise PolicySizeMismatch(f"{e} (task={task}{hint})", e.sizes) from None


def load_policy(path, obs_dim: int | None = None, act_dim: int | None = None) -> Policy:
    """A dexrl policy file, a dexrl run checkpoint (its policy) or an mjrl policy pickle; a run folder
    stands for its policy.pt (written at the end), or its latest checkpoint if that is newer or alone."""
    path = policy_file(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {path} does not exist")
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as f:
            start = f.read(4)
        if start == b"PK\x03\x04":  # a zip's start without its end: a torch file cut short
            raise ValueError(f"policy file {path} is a damaged torch file (truncated: no zip directory)")
        if start[:1] != b"\x80":  # every pickle of protocol 2 or later, the mjrl ones too, starts so
            raise ValueError(f"policy file {path} is neither a dexrl policy (a torch file) nor an mjrl policy "
                             f"pickle: it starts with {start!r}")
        return load_mjrl_policy(path, obs_dim, act_dim)
    try:
        record = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:  # torch's refusal of anything but tensors and plain containers
        raise ValueError(f"policy file {path} holds Python objects other than tensors (a module saved with "
                         "torch.save?), which dexrl does not unpickle: save the policy with "
                         "dexrl.policies.save_policy") from None
    except Exception as e:  # a damaged zip: torch's own message, with the file's name
        message = re.sub(r"\x1b\[[0-9;]*m", "", str(e)).splitlines()[0]  # without terminal colours
        raise ValueError(f"policy file {path} is damaged or not a torch file: {message}") from None
    if isinstance(record, dict) and "policy" in record:  # a run checkpoint
        record = record["policy"]
    return policy_from_record(record, path, obs_dim, act_dim)
