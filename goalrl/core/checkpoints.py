"""Checkpoints are data: written as tensors and plain values, read back with ``weights_only=True``.

A ``.pt`` file is a pickle, and an ordinary ``torch.load`` of a pickle runs whatever code its author
put in it. goalrl's checkpoints (``policy_best.pt`` / ``policy_final.pt`` of ``rl train``,
``model.pt`` of ``vision train``) hold only tensors, dicts, lists, tuples, strings, numbers, bools
and None, which torch's restricted unpickler (``weights_only=True``) reads without running code.

* ``plain(obj)``: ``obj`` as such values (the savers pass their configs and histories through
  it): dataclasses and mappings become dicts, numpy scalars and arrays Python numbers and lists,
  paths strings; anything else is a TypeError before a byte is written.
* ``load_checkpoint(path, keys)``: the dict in ``path``, or ``CheckpointError`` (a ValueError, so
  the CLI prints it as one line) naming the file: a pickled object that would run code, a
  truncated, corrupt or foreign file, a payload that is not a dict or lacks one of ``keys``.
  Nothing in the file runs.
"""

from __future__ import annotations

import dataclasses
import pickle
import re
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path, PurePath
from typing import Any


class CheckpointError(ValueError):
    """``PATH: not a goalrl checkpoint (WHY)``."""

    def __init__(self, path: str | Path, why: str) -> None:
        super().__init__(f"{path}: not a goalrl checkpoint ({why})")
        self.path = Path(path)
        self.why = why


def plain(obj: Any, where: str = "checkpoint") -> Any:
    """``obj`` as tensors and plain values only (see the module doc); TypeError naming ``where``."""
    import numpy as np
    import torch

    if isinstance(obj, np.generic):  # before float: np.float64 is one, and pickles as numpy
        return obj.item()
    if obj is None or isinstance(obj, bool | int | float | str | bytes | torch.Tensor):
        return obj
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, PurePath):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        obj = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {_key(k, where): plain(v, f"{where}[{k!r}]") for k, v in obj.items()}
    if isinstance(obj, tuple):
        return tuple(plain(v, f"{where}[{i}]") for i, v in enumerate(obj))
    if isinstance(obj, list):
        return [plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    raise TypeError(f"{where}: a {type(obj).__name__} is not a tensor or plain value; "
                    "checkpoints hold tensors, dicts, lists, strings and numbers only")


def _key(key: Any, where: str) -> Any:
    if isinstance(key, str | int | bool) or key is None:
        return key
    raise TypeError(f"{where}: key {key!r} is a {type(key).__name__}, not a string or integer")


def load_checkpoint(path: str | Path, keys: Sequence[str] = ()) -> dict[str, Any]:
    """The dict stored in ``path`` (tensors on the CPU), read without running any code.

    CheckpointError for a pickled object (``os.system`` and the like), a truncated, corrupt or
    foreign file, a payload other than a dict, or one without each of ``keys``. OSError (a folder,
    no permission) is raised as it is.
    """
    import torch

    try:
        with warnings.catch_warnings():  # e.g. "pickle protocol 4" from a foreign file
            warnings.simplefilter("ignore")
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except OSError:
        raise
    except pickle.UnpicklingError as exc:
        found = re.search(r"GLOBAL (\S+)", str(exc))
        if found:
            why = (f"it holds a pickled {found.group(1)}, which could run code; goalrl loads "
                   "tensors and plain values only")
        else:
            why = "not a torch file of tensors and plain values"
        raise CheckpointError(path, why) from None
    except Exception as exc:  # truncated zip, garbage bytes, an empty file, ...
        raise CheckpointError(path, f"truncated or corrupt: {type(exc).__name__}") from None
    if not isinstance(payload, dict):
        raise CheckpointError(path, f"it holds a {type(payload).__name__}, not a dict")
    missing = [k for k in keys if k not in payload]
    if missing:
        raise CheckpointError(path, f"no {missing[0]!r} in it")
    return payload


def require(path: str | Path, value: Any, name: str, kind: type | tuple[type, ...]) -> Any:
    """``value`` when it is a ``kind``; CheckpointError naming ``name`` otherwise."""
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        ok = False
    else:
        ok = isinstance(value, kind)
    if not ok:
        names = "/".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
        raise CheckpointError(path, f"{name} is a {type(value).__name__}, expected {names}")
    return value
