"""Load the released mjrl Gaussian MLP policies (hand_dapg ``policies/*.pickle``).

The pickles hold ``mjrl.policies.gaussian_mlp.MLP`` objects with torch tensors in
the legacy ``torch.save`` format. They are read without mjrl, without torch's
unpickler and without executing pickled code: every global is stubbed or mapped
to a harmless replacement (see :mod:`dexrl._safe_pickle`).
"""

from __future__ import annotations

import io
import math
import struct
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dexrl._safe_pickle import NUMPY_GLOBALS, PickleLoadError, load_restricted, load_stream
from dexrl.policies.gaussian_mlp import GaussianMLP, check_sizes

__all__ = ["MjrlPolicyArrays", "load_mjrl_policy", "read_mjrl_policy_arrays"]


class _Stub:
    """Stand-in for a pickled class: keeps the pickled state in ``__dict__``."""

    def __setstate__(self, state: Any) -> None:
        if not isinstance(state, dict):
            raise PickleLoadError(f"{type(self).__name__}: expected a dict state")
        self.__dict__.update(state)


class MLPStub(_Stub):
    """mjrl.policies.gaussian_mlp.MLP"""


class FCNetworkStub(_Stub):
    """mjrl.utils.fc_network.FCNetwork"""


class ModuleListStub(_Stub):
    """torch.nn.modules.container.ModuleList"""


class LinearStub(_Stub):
    """torch.nn.modules.linear.Linear"""


class _VariableFunctionsStub:
    """Stand-in for ``torch._C._VariableFunctions`` (holds the nonlinearity)."""

    __slots__ = ()


_VARIABLE_FUNCTIONS = _VariableFunctionsStub()


class TorchFunctionRef(str):
    """Name of a ``torch._C._VariableFunctions`` function, e.g. ``'tanh'``."""

    __slots__ = ()


def _safe_getattr(obj: Any, name: Any) -> TorchFunctionRef:
    # Replaces builtins.getattr: only ``getattr(torch._C._VariableFunctions, name)``.
    if obj is not _VARIABLE_FUNCTIONS or not isinstance(name, str):
        raise PickleLoadError(
            "pickle calls getattr on something other than torch._C._VariableFunctions"
        )
    return TorchFunctionRef(name)


def _no_backend() -> None:
    # Replaces torch.nn.backends.thnn._get_thnn_function_backend (gone from torch).
    return None


def _rebuild_tensor_v2(storage, storage_offset, size, stride, requires_grad, backward_hooks, *_):
    """Tensor -> numpy array; indexing (bounds-checked) instead of as_strided."""
    if not isinstance(storage, np.ndarray) or storage.ndim != 1:
        raise PickleLoadError("tensor without a decoded storage")
    if len(size) != len(stride):
        raise PickleLoadError("tensor size and stride differ in length")
    if math.prod(int(n) for n in size) > storage.size or min(size, default=0) < 0:
        raise PickleLoadError(f"tensor of size {tuple(size)} does not fit its storage")
    idx = np.asarray(int(storage_offset), dtype=np.int64)
    for axis, (n, s) in enumerate(zip(size, stride)):
        shape = [1] * len(size)
        shape[axis] = int(n)
        idx = idx + (np.arange(int(n), dtype=np.int64) * int(s)).reshape(shape)
    if idx.size and (idx.min() < 0 or idx.max() >= storage.size):
        raise PickleLoadError("tensor reaches outside its storage")
    return storage[idx].copy()


def _rebuild_parameter(data, requires_grad, backward_hooks, *_):
    return data


_STORAGE_DTYPES = {
    "FloatStorage": "f4",
    "DoubleStorage": "f8",
    "HalfStorage": "f2",
    "LongStorage": "i8",
    "IntStorage": "i4",
    "ShortStorage": "i2",
    "CharStorage": "i1",
    "ByteStorage": "u1",
    "BoolStorage": "?",
}


class _StorageType(str):
    """Stand-in for ``torch.FloatStorage`` etc. in the legacy stream."""

    __slots__ = ()


_LEGACY_MAGIC = 0x1950A86A20F9469CFC6C
_LEGACY_PROTOCOL = 1001
_LEGACY_GLOBALS = {("torch", n): _StorageType(n) for n in _STORAGE_DTYPES}


def _load_from_bytes(b: bytes) -> np.ndarray:
    """Decode ``torch.storage._load_from_bytes(b)``: a legacy torch.save stream of one storage."""
    if not isinstance(b, bytes):
        raise PickleLoadError("torch storage is not stored as bytes")
    src = "torch storage stream"
    f = io.BytesIO(b)

    magic = load_stream(f, {}, src)
    if magic != _LEGACY_MAGIC:
        raise PickleLoadError(f"{src}: bad magic number")
    if load_stream(f, {}, src) != _LEGACY_PROTOCOL:
        raise PickleLoadError(f"{src}: unsupported protocol version")
    sys_info = load_stream(f, {}, src)
    if not isinstance(sys_info, dict):
        raise PickleLoadError(f"{src}: bad sys_info")
    order = "<" if sys_info.get("little_endian", True) else ">"

    storages: dict[str, tuple[str, int]] = {}

    def persistent_load(pid):
        if not (isinstance(pid, tuple) and len(pid) == 6 and pid[0] == "storage"):
            raise PickleLoadError(f"{src}: unsupported persistent id {pid!r}")
        _, stype, key, _location, numel, view = pid
        if not isinstance(stype, _StorageType) or view is not None:
            raise PickleLoadError(f"{src}: unsupported storage {stype!r} / view {view!r}")
        storages[str(key)] = (_STORAGE_DTYPES[stype], int(numel))
        return ("storage", str(key))

    ref = load_stream(f, _LEGACY_GLOBALS, src, persistent_load=persistent_load)
    keys = load_stream(f, {}, src)
    if not isinstance(keys, list):
        raise PickleLoadError(f"{src}: bad storage key list")
    data = {}
    for key in keys:
        code, numel = storages[key]
        dtype = np.dtype(order + code)
        (count,) = struct.unpack("<q", _read_exact(f, 8, src))
        if count != numel:
            raise PickleLoadError(f"{src}: storage has {count} elements, expected {numel}")
        raw = _read_exact(f, count * dtype.itemsize, src)
        data[key] = np.frombuffer(raw, dtype=dtype).astype(code)
    if f.read(1):
        raise PickleLoadError(f"{src}: unexpected data after the storages")
    if not (isinstance(ref, tuple) and ref[0] == "storage" and ref[1] in data):
        raise PickleLoadError(f"{src}: expected a single storage")
    return data[ref[1]]


def _read_exact(f, n, src):
    raw = f.read(n)
    if len(raw) != n:
        raise PickleLoadError(f"{src}: truncated storage data")
    return raw


_POLICY_GLOBALS: dict[tuple[str, str], Any] = {
    **NUMPY_GLOBALS,
    ("mjrl.policies.gaussian_mlp", "MLP"): MLPStub,
    ("mjrl.utils.fc_network", "FCNetwork"): FCNetworkStub,
    ("torch.nn.modules.container", "ModuleList"): ModuleListStub,
    ("torch.nn.modules.linear", "Linear"): LinearStub,
    ("torch.nn.backends.thnn", "_get_thnn_function_backend"): _no_backend,
    ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
    ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor_v2,
    ("torch.storage", "_load_from_bytes"): _load_from_bytes,
    ("collections", "OrderedDict"): OrderedDict,
    ("builtins", "getattr"): _safe_getattr,
    ("torch._C", "_VariableFunctions"): _VARIABLE_FUNCTIONS,
}


@dataclass(frozen=True)
class MjrlPolicyArrays:
    """The raw numpy arrays of an mjrl policy, as stored (float32)."""

    layer_sizes: tuple[int, ...]  # (obs_dim, *hidden, act_dim)
    weights: list[np.ndarray]  # [out, in] per layer
    biases: list[np.ndarray]
    log_std: np.ndarray
    min_log_std: float
    in_shift: np.ndarray
    in_scale: np.ndarray
    out_shift: np.ndarray
    out_scale: np.ndarray

    @property
    def obs_dim(self) -> int:
        return self.layer_sizes[0]

    @property
    def act_dim(self) -> int:
        return self.layer_sizes[-1]


def read_mjrl_policy_arrays(path: str | Path) -> MjrlPolicyArrays:
    """Read an mjrl ``MLP`` policy pickle into numpy arrays (no mjrl, no unsafe unpickling)."""
    path = Path(path)
    obj = load_restricted(path, _POLICY_GLOBALS, what="mjrl policy pickle")

    def bad(expected: str) -> PickleLoadError:
        return PickleLoadError(f"{path}: not an mjrl policy pickle: expected {expected}")

    def attr(o, name, kind, expected):
        value = getattr(o, name, None)
        if not isinstance(value, kind):
            raise bad(expected)
        return value

    if not isinstance(obj, MLPStub):
        raise bad(f"a pickled mjrl.policies.gaussian_mlp.MLP, found {type(obj).__name__}")
    model = attr(obj, "model", FCNetworkStub, "MLP.model to be an mjrl FCNetwork")
    modules = attr(model, "_modules", dict, "FCNetwork._modules")
    fc = modules.get("fc_layers")
    if not isinstance(fc, ModuleListStub) or not isinstance(getattr(fc, "_modules", None), dict):
        raise bad("FCNetwork.fc_layers to be a torch ModuleList")
    layers = list(fc._modules.values())
    if not layers or not all(isinstance(l, LinearStub) for l in layers):
        raise bad("fc_layers to hold torch Linear layers")
    if getattr(model, "nonlinearity", None) != "tanh":
        raise bad(f"a tanh network, found nonlinearity {getattr(model, 'nonlinearity', None)!r}")

    weights, biases = [], []
    for i, layer in enumerate(layers):
        params = getattr(layer, "_parameters", {})
        w, b = params.get("weight"), params.get("bias")
        if not (_is_array(w, 2) and _is_array(b, 1) and b.shape[0] == w.shape[0]):
            raise bad(f"fc_layers[{i}] to have a 2-d weight and a matching bias")
        if weights and w.shape[1] != weights[-1].shape[0]:
            raise bad(f"fc_layers[{i}] to take {weights[-1].shape[0]} inputs, it takes {w.shape[1]}")
        weights.append(w.astype(np.float32))
        biases.append(b.astype(np.float32))
    sizes = (weights[0].shape[1], *(w.shape[0] for w in weights))
    if tuple(getattr(model, "layer_sizes", sizes)) != sizes:
        raise bad(f"layer_sizes {model.layer_sizes} to match the weights {sizes}")
    obs_dim, act_dim = sizes[0], sizes[-1]

    log_std = getattr(obj, "log_std", None)
    if not (_is_array(log_std, 1) and log_std.shape[0] == act_dim):
        raise bad(f"log_std of shape ({act_dim},)")
    d = getattr(obj, "d", None)
    n_params = sum(w.size + b.size for w, b in zip(weights, biases)) + act_dim
    if d is not None and int(d) != n_params:
        raise bad(f"d={int(d)} parameters, the arrays hold {n_params}")

    def transform(name, dim, identity):
        value = getattr(model, name, None)
        if value is None:  # not set: identity
            return np.full(dim, identity, dtype=np.float32)
        if not (_is_array(value, 1) and value.shape[0] == dim):
            raise bad(f"model.{name} of shape ({dim},)")
        return value.astype(np.float32)

    return MjrlPolicyArrays(
        layer_sizes=sizes,
        weights=weights,
        biases=biases,
        log_std=log_std.astype(np.float32),
        min_log_std=float(getattr(obj, "min_log_std", -3.0)),
        in_shift=transform("in_shift", obs_dim, 0.0),
        in_scale=transform("in_scale", obs_dim, 1.0),
        out_shift=transform("out_shift", act_dim, 0.0),
        out_scale=transform("out_scale", act_dim, 1.0),
    )


def _is_array(x: Any, ndim: int) -> bool:
    return isinstance(x, np.ndarray) and x.ndim == ndim and x.dtype.kind == "f"


def load_mjrl_policy(
    path: str | Path, obs_dim: int | None = None, act_dim: int | None = None
) -> GaussianMLP:
    """Load a released mjrl policy pickle as a :class:`GaussianMLP`.

    ``obs_dim`` / ``act_dim``, if given, must match the file's sizes (ValueError otherwise).
    """
    arrays = read_mjrl_policy_arrays(path)
    check_sizes(path, arrays.obs_dim, arrays.act_dim, obs_dim, act_dim)
    net = GaussianMLP(
        arrays.obs_dim,
        arrays.act_dim,
        hidden_sizes=arrays.layer_sizes[1:-1],
        min_log_std=arrays.min_log_std,
    )
    with torch.no_grad():
        for layer, w, b in zip(net.layers, arrays.weights, arrays.biases):
            layer.weight.copy_(torch.from_numpy(w))
            layer.bias.copy_(torch.from_numpy(b))
        net.log_std.copy_(torch.from_numpy(arrays.log_std))
    net.set_transformations(arrays.in_shift, arrays.in_scale, arrays.out_shift, arrays.out_scale)
    return net
