"""Restricted unpickling: load pickles whose globals come from an explicit allowlist.

Nothing outside the allowlist is imported or called; any other global raises
:class:`ForbiddenGlobalError`. Nor can a pickle alter what it may use: its BUILD
instructions (state set on an object) reach only instances of the allowed classes
(numpy arrays, the loaders' stand-ins), and a dtype only once, as a plain number
or string type (no fields, subarrays or void bytes, whose sizes and offsets a
crafted file could point anywhere in memory, and no later resizing under an array
that uses it; numpy's flags for it, which say whether its items are pointers). Nor can it make an array hold pointers from its bytes: no array of
Python objects takes items from the file, and ndarray is never called on a buffer
(numpy pickles arrays through _reconstruct). Used by the hand_dapg demo and mjrl
policy loaders.
"""

from __future__ import annotations

import copy
import io
import pickle
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy._core import multiarray as _np_multiarray

from ._errors import one_line

__all__ = [
    "PickleLoadError",
    "ForbiddenGlobalError",
    "NUMPY_GLOBALS",
    "RestrictedUnpickler",
    "load_restricted",
    "loads_restricted",
    "load_stream",
]

# numpy pickles written with numpy < 2 name ``numpy.core``; numpy >= 2 moved it to ``numpy._core``.
NUMPY_GLOBALS: dict[tuple[str, str], Any] = {}
for _mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
    NUMPY_GLOBALS[(_mod, "_reconstruct")] = _np_multiarray._reconstruct
    NUMPY_GLOBALS[(_mod, "scalar")] = _np_multiarray.scalar
NUMPY_GLOBALS[("numpy", "ndarray")] = np.ndarray
NUMPY_GLOBALS[("numpy", "dtype")] = np.dtype


class PickleLoadError(ValueError):
    """A pickle file could not be loaded (missing data, corrupt, or wrong content)."""


class ForbiddenGlobalError(PickleLoadError):
    """The pickle references a global that is not on the allowlist (``module``, ``name``)."""

    def __init__(self, message: str, module: str = "", name: str = ""):
        super().__init__(message)
        self.module, self.name = module, name


class RestrictedUnpickler(pickle._Unpickler):
    """Unpickler whose ``find_class`` only resolves names in ``allowed``, and whose BUILD only sets the
    state of allowed classes' instances (the pure-Python unpickler: the C one's BUILD cannot be checked).

    ``allowed`` maps ``(module, name)`` to the object to return; ``source`` names the
    data in error messages; ``persistent_load`` optionally handles persistent ids.
    """

    def __init__(
        self,
        file: io.BufferedIOBase,
        allowed: Mapping[tuple[str, str], Any],
        source: str,
        *,
        encoding: str = "ASCII",
        persistent_load: Callable[[Any], Any] | None = None,
    ) -> None:
        super().__init__(file, encoding=encoding)
        self._allowed = allowed
        self._classes = tuple({v for v in allowed.values() if isinstance(v, type)})
        self._built_dtypes: list[np.dtype] = []  # each takes its state once: a later BUILD could resize it
        self._source = source
        if persistent_load is not None:
            self.persistent_load = persistent_load

    def find_class(self, module: str, name: str) -> Any:
        try:
            return self._allowed[(module, name)]
        except KeyError:
            raise ForbiddenGlobalError(
                f"{self._source}: refusing to load global {module}.{name}; "
                f"this loader only allows {_describe(self._allowed)}", module, name
            ) from None

    def load_build(self) -> None:
        target = self.stack[-2]  # BUILD pops the state and sets it on the object below it
        state = self.stack[-1]
        if isinstance(target, np.dtype):
            plain = isinstance(state, tuple) and len(state) >= 5 and state[2:5] == (None, None, None)
            if not plain:
                raise ForbiddenGlobalError(f"{self._source}: refusing a dtype with fields or subarrays")
            if target.kind not in "biufcSU":
                raise ForbiddenGlobalError(f"{self._source}: refusing a dtype of kind {target.kind!r} "
                                           "(these files hold numbers and strings)")
            if any(target is d for d in self._built_dtypes):
                raise ForbiddenGlobalError(f"{self._source}: refusing to set a dtype's state twice")
            self._built_dtypes.append(target)
        elif isinstance(target, type) or not isinstance(target, self._classes):
            raise ForbiddenGlobalError(f"{self._source}: refusing to set the state of {type(target).__name__} "
                                       f"{target!r:.60}: only instances of the allowed classes take state")
        elif isinstance(target, np.ndarray) and (not isinstance(state, tuple) or any(
                isinstance(s, np.dtype) and s.hasobject for s in state)):
            raise ForbiddenGlobalError(f"{self._source}: refusing an array of Python objects, or an array "
                                       "state that is no tuple (numpy writes one); these files hold numbers")
        super().load_build()
        if isinstance(target, np.dtype):
            numpys = np.dtype(target.str)
            if (target.flags, target.itemsize) != (numpys.flags, numpys.itemsize):
                raise ForbiddenGlobalError(f"{self._source}: refusing a dtype whose flags or size are not numpy's "
                                           f"for {target.str} (the flags say whether its items are pointers)")

    def _refuse_array_constructor(self, cls: Any) -> None:
        if isinstance(cls, type) and issubclass(cls, np.ndarray):
            raise ForbiddenGlobalError(f"{self._source}: refusing to call numpy.ndarray (it would take an array's "
                                       "items from the file's bytes); numpy pickles arrays through _reconstruct")

    def load_reduce(self) -> None:
        self._refuse_array_constructor(self.stack[-2])  # REDUCE calls the object below its argument tuple
        super().load_reduce()

    def load_newobj(self) -> None:
        self._refuse_array_constructor(self.stack[-2])  # cls.__new__(cls, *args)
        super().load_newobj()

    def load_newobj_ex(self) -> None:
        self._refuse_array_constructor(self.stack[-3])  # cls.__new__(cls, *args, **kwargs)
        super().load_newobj_ex()

    def _instantiate(self, klass: Any, args: tuple) -> None:  # OBJ and INST: klass(*args)
        self._refuse_array_constructor(klass)
        super()._instantiate(klass, args)

    dispatch = dict(pickle._Unpickler.dispatch)
    dispatch[pickle.BUILD[0]] = load_build
    dispatch[pickle.REDUCE[0]] = load_reduce
    dispatch[pickle.NEWOBJ[0]] = load_newobj
    dispatch[pickle.NEWOBJ_EX[0]] = load_newobj_ex


def _describe(allowed: Mapping[tuple[str, str], Any]) -> str:
    names = sorted({f"{m}.{n}" for m, n in allowed})
    return ", ".join(names) if names else "no globals"


def loads_restricted(
    data: bytes,
    allowed: Mapping[tuple[str, str], Any],
    source: str,
    *,
    encoding: str = "ASCII",
) -> Any:
    """Unpickle ``data`` (one whole pickle) with :class:`RestrictedUnpickler`; errors become
    :class:`PickleLoadError`."""
    f = io.BytesIO(data)
    obj = load_stream(f, allowed, source, encoding=encoding)
    if f.read(1):
        raise PickleLoadError(f"{source}: unexpected data after the end of the pickle")
    return obj


def load_stream(
    f: io.BufferedIOBase,
    allowed: Mapping[tuple[str, str], Any],
    source: str,
    *,
    encoding: str = "ASCII",
    persistent_load: Callable[[Any], Any] | None = None,
) -> Any:
    """Read one pickle from ``f`` at its current position (may be followed by more data)."""
    unpickler = RestrictedUnpickler(
        f, allowed, source, encoding=encoding, persistent_load=persistent_load
    )
    try:
        return unpickler.load()
    except PickleLoadError as exc:
        if str(exc).startswith(source):
            raise
        named = copy.copy(exc)  # its kind and attributes (a ForbiddenGlobalError's module and name) kept
        named.args = (f"{source}: {exc}",)
        raise named from exc
    except Exception as exc:  # truncated/corrupt streams raise many exception types
        if isinstance(exc, EOFError) and not str(exc):
            reason = "the file ends inside it"
        else:  # one line: messages reach the CLI's one-line errors
            reason = f"{type(exc).__name__}: {one_line(exc)}"
        raise PickleLoadError(f"{source}: truncated or corrupt pickle ({reason})") from exc


def load_restricted(
    path: str | Path,
    allowed: Mapping[tuple[str, str], Any],
    *,
    encoding: str = "ASCII",
    what: str = "pickle",
) -> Any:
    """Read the file at ``path`` and unpickle it with only the ``allowed`` globals.

    Raises FileNotFoundError if it is missing and :class:`PickleLoadError` (a
    ValueError) if it is empty, truncated, corrupt or uses another global.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} file not found: {path}")
    data = path.read_bytes()
    if not data:
        raise PickleLoadError(f"{path}: file is empty, expected a {what}")
    return loads_restricted(data, allowed, str(path), encoding=encoding)
