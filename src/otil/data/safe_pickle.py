"""Unpickling demonstration files without running code from them.

ROT's ``expert_demos.pkl`` and ``imitation``'s rollout pickles are pickles,
and a plain ``pickle.load`` of a crafted one runs whatever it names. This
unpickler resolves only the globals those formats contain: Python's plain
containers and numbers, numpy arrays, dtypes and scalars, and imitation's
``Trajectory`` / ``TrajectoryWithRew`` (read as plain records with the same
fields when the imitation package is not installed). Any other global is
refused with :class:`UnsafePickleError` before anything is called.

This narrows what a file can do; it does not make a pickle from an untrusted
source safe to open with any other tool.
"""

from __future__ import annotations

import importlib
import pickle
from typing import IO, Any

from otil.data.demos import DemoError

_BUILTINS = {"list", "dict", "tuple", "set", "frozenset", "int", "float", "complex", "bool", "str", "bytes",
             "bytearray", "slice", "object"}
_NUMPY = {
    ("numpy", "ndarray"), ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"), ("numpy._core.numeric", "_frombuffer"),
}
_IMITATION = {("imitation.data.types", "Trajectory"), ("imitation.data.types", "TrajectoryWithRew")}


class UnsafePickleError(DemoError):
    """A pickle that names something other than plain data (it would run code when unpickled)."""


class TrajectoryRecord:
    """Stands in for imitation's trajectory classes when imitation is not installed: the same fields."""

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def __repr__(self) -> str:
        return f"TrajectoryRecord({', '.join(sorted(self.__dict__))})"


class RestrictedUnpickler(pickle.Unpickler):
    """A :class:`pickle.Unpickler` whose ``find_class`` admits only the globals of demonstration formats."""

    def find_class(self, module: str, name: str) -> Any:
        if module == "builtins" and name in _BUILTINS:
            return getattr(importlib.import_module("builtins"), name)
        if (module, name) in _NUMPY or (module == "numpy.dtypes" and name.endswith("DType")):
            return getattr(importlib.import_module(module), name)
        if module == "_codecs" and name == "encode":  # how protocol 2 writes bytes (numpy's array data)
            import _codecs

            return _codecs.encode
        if module == "copyreg" and name == "_reconstructor":  # protocol 0/1 objects; the classes are checked here
            import copyreg

            return copyreg._reconstructor
        if (module, name) in _IMITATION:
            try:
                return getattr(importlib.import_module(module), name)
            except ImportError:
                return TrajectoryRecord
        raise UnsafePickleError(f"refusing to unpickle {module}.{name}: demonstration pickles hold only lists, "
                                "dicts, numbers, numpy arrays and imitation trajectories, and anything else "
                                "could run code. Only open pickles from a source you trust")


def load_restricted(f: IO[bytes]) -> Any:
    """Unpickle demonstration data with :class:`RestrictedUnpickler` (never a plain ``pickle.load``)."""
    return RestrictedUnpickler(f).load()
