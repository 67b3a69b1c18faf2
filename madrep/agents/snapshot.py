"""Snapshots of a live agent as plain data, so that ``torch.load(weights_only=True)`` reads them back.

An agent is a graph of Python objects: networks and optimisers, replay memories with their sum trees,
manager tables, option graphs (dicts keyed by tuples and bytes), numpy generators. :func:`pack` turns it
into nested dicts, lists, numbers, strings, bytes and tensors (numpy arrays as their raw bytes in a
``uint8`` tensor, so every dtype round-trips bit for bit); :func:`unpack` builds it again.

- Shared references stay shared (a worker's ``rng`` *is* its learner's; an optimiser's parameters *are*
  its network's): every object is packed once, later sightings become references. A numpy view stays a
  view of its (packed) owner: the (W, b) views of a flat parameter vector, the rows of a sum tree.
- Objects are rebuilt only from classes of madrep, ``torch.nn``, ``torch.optim`` and ``gymnasium.spaces`` (``cls.__new__`` and
  their ``__dict__`` / ``__setstate__``, as pickle does, but never a callable named by the file).
- What cannot be data (functions, environments, spaces, modules) is packed as *live*: :func:`unpack` takes
  it from ``fresh``, the same agent freshly built from the run's config, at the same place in the graph.
"""
from __future__ import annotations

import collections
import importlib
import random
import types
from typing import Any

import numpy as np
import torch

from madrep.errors import RunDirError

_ALLOWED = ("madrep.", "torch.nn.", "torch.optim.", "gymnasium.spaces.")
_PRIMITIVE = (type(None), bool, int, float, str, bytes)
_LIVE = (types.FunctionType, types.BuiltinFunctionType, types.ModuleType, type, types.MethodWrapperType, types.LambdaType)


def _is_live(obj: Any) -> bool:
    if isinstance(obj, _LIVE):
        return True
    mod = type(obj).__module__
    return mod.startswith(("gymnasium", "ale_py")) and not mod.startswith("gymnasium.spaces.")  # environments, wrappers


def _array(a: np.ndarray) -> dict[str, Any]:
    """An array's raw bytes, its trailing zero bytes left out (the unfilled end of a replay memory)."""
    fortran = a.flags.f_contiguous and not a.flags.c_contiguous  # kept in its own layout (BLAS paths follow it)
    a = a.T if fortran else a if a.flags.c_contiguous else a.copy(order="C")  # (np.ascontiguousarray makes a 0-d array 1-d)
    if a.dtype.hasobject:
        raise TypeError("object arrays cannot be checkpointed")
    flat = a.reshape(-1).view(np.uint8)
    nonzero = flat[::-1] != 0
    end = len(flat) - int(np.argmax(nonzero)) if nonzero.any() else 0
    return {"dtype": a.dtype.str, "shape": list(a.shape), "fortran": fortran, "nbytes": len(flat), "data": torch.from_numpy(flat[:end].copy())}


def _owner(a: np.ndarray) -> np.ndarray | None:
    """The C-contiguous array that owns ``a``'s memory (``a`` itself when it owns it); None when a non-array owns it."""
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a if a.base is None and a.flags.c_contiguous else None


def _from_array(node: dict[str, Any]) -> np.ndarray:
    flat = np.zeros(int(node["nbytes"]), dtype=np.uint8)
    data = node["data"].numpy()
    flat[: len(data)] = data
    out = flat.view(np.dtype(node["dtype"])).reshape(tuple(node["shape"]))
    return out.T if node.get("fortran") else out


class _Packer:
    def __init__(self) -> None:
        self.ids: dict[int, int] = {}
        self.keep: list[Any] = []  # holds every packed object, so that no id is reused while packing

    def pack(self, obj: Any) -> Any:
        if isinstance(obj, _PRIMITIVE):
            return obj
        if isinstance(obj, np.generic):
            return {"t": "scalar", "dtype": obj.dtype.str, "data": obj.tobytes()}
        if isinstance(obj, np.dtype):
            return {"t": "dtype", "v": obj.str}
        if isinstance(obj, tuple) and not hasattr(obj, "_fields"):
            return {"t": "tuple", "v": [self.pack(v) for v in obj]}
        if isinstance(obj, frozenset):
            return {"t": "frozenset", "v": [self.pack(v) for v in obj]}
        if _is_live(obj) and not isinstance(obj, types.MethodType):
            return {"t": "live"}
        ref = self.ids.get(id(obj))
        if ref is not None:
            return {"t": "ref", "id": ref}
        i = self.ids[id(obj)] = len(self.ids)
        self.keep.append(obj)
        if isinstance(obj, torch.Tensor):
            t = obj.detach().clone()
            return {"t": "tensor", "id": i, "v": t, "param": isinstance(obj, torch.nn.Parameter), "grad": bool(obj.requires_grad)}
        if isinstance(obj, np.ndarray):
            base = _owner(obj)
            if base is not None and base is not obj:  # a view (W, b of a flat parameter vector; rows of a sum tree)
                off = obj.__array_interface__["data"][0] - base.__array_interface__["data"][0]
                return {"t": "view", "id": i, "base": self.pack(base), "offset": int(off), "shape": list(obj.shape),
                        "strides": list(obj.strides), "dtype": obj.dtype.str}
            return {"t": "array", "id": i, **_array(obj)}
        if isinstance(obj, np.random.Generator):
            return {"t": "generator", "id": i, "state": self.pack(obj.bit_generator.state)}
        if isinstance(obj, np.random.RandomState):
            return {"t": "randomstate", "id": i, "state": self.pack(obj.get_state(legacy=False))}
        if isinstance(obj, list):
            return {"t": "list", "id": i, "v": [self.pack(v) for v in obj]}
        if isinstance(obj, set):
            return {"t": "set", "id": i, "v": [self.pack(v) for v in obj]}
        if isinstance(obj, dict):
            kind = "defaultdict" if isinstance(obj, collections.defaultdict) else "ordered" if isinstance(obj, collections.OrderedDict) else "dict"
            if kind == "defaultdict" and obj.default_factory not in (None, dict, list, int, float, set):
                raise TypeError(f"defaultdict of {obj.default_factory!r} cannot be checkpointed")
            factory = getattr(obj, "default_factory", None)
            return {"t": kind, "id": i, "factory": factory.__name__ if factory else None,
                    "k": [self.pack(k) for k in obj], "v": [self.pack(v) for v in obj.values()]}
        if isinstance(obj, types.SimpleNamespace):
            return {"t": "namespace", "id": i, "state": self.pack(dict(vars(obj)))}
        if isinstance(obj, types.MethodType):
            return {"t": "method", "id": i, "self": self.pack(obj.__self__), "name": obj.__func__.__name__}
        cls = type(obj)
        if not cls.__module__.startswith(_ALLOWED):
            raise TypeError(f"{cls.__module__}.{cls.__qualname__} cannot be checkpointed")
        custom = cls.__getstate__ is not object.__getstate__ and "__getstate__" in _own(cls)
        state = obj.__getstate__() if custom else dict(vars(obj))
        return {"t": "object", "id": i, "cls": f"{cls.__module__}:{cls.__qualname__}", "state": self.pack(state)}


def _own(cls: type) -> set[str]:
    """Names defined by ``cls`` or its bases other than ``object``."""
    return {n for c in cls.__mro__ if c is not object for n in vars(c)}


_FACTORIES = {None: None, "dict": dict, "list": list, "int": int, "float": float, "set": set}


class _Unpacker:
    def __init__(self, where: str) -> None:
        self.objs: dict[int, Any] = {}
        self.where = where

    def bad(self, why: str) -> RunDirError:
        return RunDirError(f"{self.where}: not a checkpoint of this run ({why}); rerun with --overwrite")

    def unpack(self, node: Any, fresh: Any = None) -> Any:
        if isinstance(node, _PRIMITIVE):
            return node
        if not isinstance(node, dict) or "t" not in node:
            raise self.bad(f"unexpected {type(node).__name__}")
        t = node["t"]
        if t == "scalar":
            return np.frombuffer(node["data"], dtype=np.dtype(node["dtype"]))[0]
        if t == "dtype":
            return np.dtype(node["v"])
        if t == "tuple":
            return tuple(self.unpack(v, _at(fresh, j)) for j, v in enumerate(node["v"]))
        if t == "frozenset":
            return frozenset(self.unpack(v) for v in node["v"])
        if t == "live":
            if fresh is None:
                raise self.bad("a function or environment the freshly built agent does not have")
            return fresh
        if t == "ref":
            if node["id"] not in self.objs:
                raise self.bad("a reference to nothing")
            return self.objs[node["id"]]
        i = node["id"]
        if t == "tensor":
            v = node["v"]
            out = torch.nn.Parameter(v, requires_grad=node["grad"]) if node["param"] else v.requires_grad_(node["grad"])
        elif t == "array":
            out = _from_array(node)
        elif t == "view":
            base = self.unpack(node["base"])
            out = np.ndarray(tuple(node["shape"]), np.dtype(node["dtype"]), buffer=base, offset=int(node["offset"]), strides=tuple(node["strides"]))
        elif t == "generator":
            state = self.unpack(node["state"])
            bitgen = getattr(np.random, state["bit_generator"], None)
            if not (isinstance(bitgen, type) and issubclass(bitgen, np.random.BitGenerator)):
                raise self.bad(f"unknown bit generator {state['bit_generator']!r}")
            out = np.random.Generator(bitgen())
            out.bit_generator.state = state
        elif t == "randomstate":
            out = np.random.RandomState()
            out.set_state(self.unpack(node["state"]))
        elif t == "list":
            out = self.objs[i] = []
            out.extend(self.unpack(v, _at(fresh, j)) for j, v in enumerate(node["v"]))
            return out
        elif t == "set":
            out = self.objs[i] = set()
            out.update(self.unpack(v) for v in node["v"])
            return out
        elif t in ("dict", "ordered", "defaultdict"):
            out = (collections.defaultdict(_FACTORIES[node["factory"]]) if t == "defaultdict"
                   else collections.OrderedDict() if t == "ordered" else {})
            self.objs[i] = out
            for k, v in zip(node["k"], node["v"]):
                k = self.unpack(k)
                out[k] = self.unpack(v, fresh.get(k) if isinstance(fresh, dict) else None)
            return out
        elif t == "namespace":
            out = self.objs[i] = types.SimpleNamespace()
            vars(out).update(self.unpack(node["state"], vars(fresh) if isinstance(fresh, types.SimpleNamespace) else None))
            return out
        elif t == "method":
            owner = self.unpack(node["self"], getattr(fresh, "__self__", None))
            out = getattr(owner, node["name"])
        elif t == "object":
            cls = self._class(node["cls"])
            out = self.objs[i] = cls.__new__(cls)
            fresh = fresh if type(fresh) is cls else None
            state = self.unpack(node["state"], _state_of(fresh))
            if "__setstate__" in _own(cls):
                out.__setstate__(state)
            else:
                out.__dict__.update(state)
            return out
        else:
            raise self.bad(f"unknown node {t!r}")
        self.objs[i] = out
        return out

    def _class(self, name: str) -> type:
        module, _, qual = str(name).partition(":")
        if not module.startswith(_ALLOWED):
            raise self.bad(f"class {name} is not one of madrep's, torch.nn's, torch.optim's or gymnasium.spaces'")
        try:
            obj: Any = importlib.import_module(module)
            for part in qual.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError):
            raise self.bad(f"no class {name}") from None
        if not isinstance(obj, type):
            raise self.bad(f"{name} is not a class")
        return obj


def _at(seq: Any, j: int) -> Any:
    return seq[j] if isinstance(seq, (list, tuple)) and j < len(seq) else None


def _state_of(obj: Any) -> Any:
    if obj is None:
        return None
    return obj.__getstate__() if "__getstate__" in _own(type(obj)) else vars(obj)


def pack(obj: Any) -> Any:
    """``obj`` (an agent, an environment's state, ...) as data ``torch.save`` writes and ``weights_only`` reads."""
    return _Packer().pack(obj)


def unpack(node: Any, fresh: Any = None, where: str = "checkpoint") -> Any:
    """The object :func:`pack` packed; its live parts (functions, environments) are taken from ``fresh``."""
    try:
        return _Unpacker(where).unpack(node, fresh)
    except RunDirError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, RuntimeError) as e:
        raise RunDirError(f"{where}: not a checkpoint of this run ({type(e).__name__}: {str(e).splitlines()[0][:100] if str(e) else ''}); "
                          "rerun with --overwrite") from None


# ---------------------------------------------------------------- the rest of a process's state
def global_rngs() -> dict[str, Any]:
    """Python's, numpy's legacy and torch's global generators."""
    return {"python": pack(random.getstate()), "numpy": pack(np.random.get_state(legacy=False)), "torch": torch.get_rng_state()}


def set_global_rngs(state: dict[str, Any], where: str = "checkpoint") -> None:
    v, n = unpack(state["python"], where=where), unpack(state["numpy"], where=where)
    random.setstate((v[0], tuple(v[1]), v[2]))
    np.random.set_state(n)
    torch.set_rng_state(state["torch"])


_ENV_TYPES = (np.random.Generator, np.ndarray, np.generic, *_PRIMITIVE)


def env_state(env: Any) -> Any:
    """The data attributes of an environment (its generator, state, goal, step counter): what an episode
    boundary needs to continue it (simulators such as ALE restore their own start at ``reset``)."""
    env = getattr(env, "unwrapped", env)
    keep = {k: v for k, v in vars(env).items() if _plain(v)}
    return pack(keep)


def set_env_state(env: Any, state: Any, where: str = "checkpoint") -> None:
    env = getattr(env, "unwrapped", env)
    for k, v in unpack(state, where=where).items():
        setattr(env, k, v)


def _plain(v: Any) -> bool:
    if isinstance(v, (tuple, list)):
        return all(_plain(x) for x in v)
    return isinstance(v, _ENV_TYPES)
