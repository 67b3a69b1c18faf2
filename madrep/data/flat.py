"""madrep's flat HDF5 layout: six contiguous datasets, read with one call each or memory-mapped.

``observations`` (N + E, ...), ``actions`` (N, ...), ``rewards``, ``terminations``, ``truncations``
(N,) and ``step_offsets`` (E + 1,) at the root of the file, stored contiguously and uncompressed so
that ``np.memmap`` can map each one at its byte offset (``h5py.Dataset.id.get_offset()``).
Written by :func:`write_flat` for ``.hdf5`` datasets (attribute ``madrep_layout = "flat-v1"``)
and for the ``madrep_flat.hdf5`` companion of a Minari dataset. The dataset's ``extras`` (per-observation
arrays, N + E rows each) go in an ``extras`` group, one contiguous dataset per name, read the same way.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from madrep.data.validate import check_dtype
from madrep.errors import DatasetError

FLAT_FILE = "madrep_flat.hdf5"  # flat companion of main_data.hdf5 that madrep writes beside it
FLAT_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations", "step_offsets")
EXTRAS_GROUP = "extras"  # the group of per-observation extra arrays
FLAT_LAYOUT = "flat-v1"  # the madrep_layout attribute of a flat-layout HDF5 file
MMAP_MIN_BYTES = 512 << 20  # mmap=None memory-maps flat files whose arrays total at least this
WRITE_CHUNK_BYTES = 256 << 20  # arrays are written in slices of at most this (a memory-mapped source stays on disk)


def want_mmap(mmap: bool | None, nbytes: int) -> bool:
    """Whether to memory-map ``nbytes`` of flat arrays: ``mmap`` when given, else ``$MADREP_MMAP``
    (1 / 0), else from ``MMAP_MIN_BYTES`` up."""
    if mmap is not None:
        return bool(mmap)
    env = os.environ.get("MADREP_MMAP", "").strip()
    if env in ("0", "1"):
        return env == "1"
    return nbytes >= MMAP_MIN_BYTES


def flat_arrays(f: Any, path: Path, mmap: bool | None) -> dict[str, np.ndarray]:
    """The six flat datasets of an open HDF5 file and (key ``extras``) its extras, read whole or memory-mapped
    (contiguous, uncompressed datasets only; anything else is read)."""
    import h5py

    dsets = {}
    for k in FLAT_FIELDS:
        d = f.get(k)
        if not isinstance(d, h5py.Dataset):
            raise DatasetError(f"{path}: {k}: missing (flat layout needs {', '.join(FLAT_FIELDS)})")
        check_dtype(str(path), k, np.empty(0, d.dtype), allow_bool=k in ("terminations", "truncations"))
        dsets[k] = d
    group = f.get(EXTRAS_GROUP)
    extras = {}
    if isinstance(group, h5py.Group):
        for k, d in group.items():
            if not isinstance(d, h5py.Dataset):
                raise DatasetError(f"{path}: {EXTRAS_GROUP}/{k}: not a dataset")
            check_dtype(str(path), f"{EXTRAS_GROUP}/{k}", np.empty(0, d.dtype), allow_bool=True)
            extras[k] = d
    use_map = want_mmap(mmap, sum(int(d.size) * d.dtype.itemsize for d in (*dsets.values(), *extras.values())))
    out: dict[str, Any] = {k: _read(d, path, use_map) for k, d in dsets.items()}
    out["extras"] = {k: _read(d, path, use_map) for k, d in extras.items()}
    return out


def _read(d: Any, path: Path, use_map: bool) -> np.ndarray:
    """One h5py dataset, memory-mapped (``use_map``, contiguous and uncompressed) or read whole."""
    offset = d.id.get_offset() if use_map and d.chunks is None and d.compression is None and d.size else None
    if offset is not None:
        return np.memmap(path, dtype=d.dtype, mode="r", offset=offset, shape=d.shape)
    out = np.empty(d.shape, d.dtype)
    if d.size:
        d.read_direct(out)
    return out


def write_flat(f: Any, ds: Any) -> None:
    """The six arrays of ``ds`` and its extras into the open h5py file ``f`` (contiguous, uncompressed: memory-mappable)."""
    for k in FLAT_FIELDS:
        _write_array(f, k, getattr(ds, k))
    extras = getattr(ds, "extras", None) or {}
    if extras:
        group = f.create_group(EXTRAS_GROUP)
        for k in sorted(extras):
            _write_array(group, k, extras[k])


def _write_array(group: Any, name: str, arr: Any) -> None:
    """One contiguous dataset, written in slices of at most ``WRITE_CHUNK_BYTES`` (a 12 GB ``np.memmap`` of frames
    is copied through a bounded buffer, never read whole)."""
    arr = np.asarray(arr)
    if arr.nbytes <= WRITE_CHUNK_BYTES or arr.ndim == 0:
        group.create_dataset(name, data=np.ascontiguousarray(arr))
        return
    d = group.create_dataset(name, shape=arr.shape, dtype=arr.dtype)
    rows = max(1, WRITE_CHUNK_BYTES // max(arr[0].nbytes, 1))
    for a in range(0, len(arr), rows):
        d[a : a + rows] = np.ascontiguousarray(arr[a : a + rows])
