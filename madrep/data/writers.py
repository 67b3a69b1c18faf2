"""Write datasets as Minari datasets, Minari-layout HDF5 files or OGBench-layout ``.npz``, atomically."""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import tempfile
import warnings
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from madrep.atomic import _json_default, atomic_path, clean_dir, clean_tree, exclusive
from madrep.space import check_room, run_in_child, space_guard
from madrep.data.dataset import Dataset
from madrep.data.flat import FLAT_FIELDS, FLAT_FILE, FLAT_LAYOUT, write_flat
from madrep.data.readers import is_dataset_path, looks_like_id, main_file_stamp, minari_root
from madrep.data.spaces import deserialize, fits_space, infer_action_space, infer_observation_space, serialize
from madrep.data.validate import validate_dataset
from madrep.errors import BadInput

FORMATS = ("minari", "hdf5", "npz")
MINARI_INFO_KEYS = ("author", "author_email", "code_permalink", "description", "requirements")
FLAT_MAX_BYTES = 1 << 30  # write the flat companion by default up to this many bytes of arrays
# metadata keys that describe a particular file, not the data: never carried over into another file
_FILE_KEYS = {
    "format", "dataset_id", "observation_space", "action_space", "minari_version", "data_format",
    "jpeg_encoding", "total_episodes", "total_steps", "dataset_size", "env_spec", "eval_env_spec",
    "env_id", "env_kwargs", "policy", "extras", "author", "author_email", "code_permalink", "description", "requirements",
}


SUFFIX_FORMATS = {".hdf5": "hdf5", ".h5": "hdf5", ".npz": "npz"}


def infer_format(dest: str | Path, format: str | None) -> str:
    """The dataset format for ``dest``: ``format`` when given, else from the suffix (``.hdf5`` /
    ``.h5`` -> hdf5, ``.npz`` -> npz, anything else -> minari). A format that contradicts the
    suffix (``--format npz --out x.hdf5``) is BadInput."""
    by_suffix = SUFFIX_FORMATS.get(Path(str(dest)).suffix.lower())
    if format is None:
        return by_suffix or "minari"
    if format not in FORMATS:
        raise BadInput(f"--format: unknown dataset format {format!r} (choose from {', '.join(FORMATS)})")
    if by_suffix is not None and by_suffix != format:
        raise BadInput(f"--format {format} with {dest}: the suffix says {by_suffix}; drop --format or change the file name")
    return format


def write_dataset(
    dataset: Dataset,
    dest: str | Path,
    *,
    format: str | None = None,
    dataset_id: str | None = None,
    env_id: str | None = None,
    env_kwargs: dict | None = None,
    policy: str | None = None,
    metadata: dict | None = None,
    observation_space: Any = None,
    action_space: Any = None,
    overwrite: bool = False,
    progress: bool = False,
    flat_companion: bool | None = None,
    layout: str = "flat",
) -> Path:
    """Validate ``dataset`` and write it to ``dest``; return the path written.

    ``format`` None: from ``dest``'s suffix (:func:`infer_format`). ``"minari"``: ``dest`` is a Minari id (a string like ``madrep/grid-random-v0``, written
    under ``MINARI_DATASETS_PATH``) or a directory (a Path, an existing path, or a string starting
    with ``/``, ``.`` or ``~``), holding ``data/main_data.hdf5`` + ``metadata.json``. ``"hdf5"``: one file in the
    ``layout`` below with a JSON ``madrep_metadata`` attribute. ``"npz"``: OGBench's per-row layout.
    Unset ``env_id``/``env_kwargs``/``policy`` fall back to ``dataset.metadata``. Built beside the
    destination and renamed into place; an existing dataset is replaced only with ``overwrite=True``.
    ``progress`` shows a tqdm bar over episodes. ``flat_companion`` (Minari only; default: when
    the arrays total at most 1 GiB) also stores them contiguously in ``data/madrep_flat.hdf5``,
    which :func:`load_dataset` reads instead of the episode groups while main_data.hdf5 is unchanged.
    ``layout`` (hdf5 only): ``"flat"`` (default) six contiguous arrays with ``step_offsets``, written in
    one call each and memory-mappable on read (``madrep.data.flat``); ``"episodes"``: Minari's layout,
    one ``episode_<i>`` group per episode (slow to write: HDF5 pays per object).
    """
    if layout not in ("flat", "episodes"):
        raise BadInput(f"layout: unknown HDF5 layout {layout!r} (choose flat or episodes)")
    format = infer_format(dest, format)
    validate_dataset(dataset, dataset.source or "dataset to write")
    base = dict(dataset.metadata)
    env_id = env_id if env_id is not None else base.get("env_id")
    env_kwargs = dict(env_kwargs if env_kwargs is not None else (base.get("env_kwargs") or {}))
    policy = policy if policy is not None else base.get("policy")
    extra = {k: v for k, v in base.items() if k not in _FILE_KEYS and not k.startswith("_")}
    info = {k: base[k] for k in MINARI_INFO_KEYS if base.get(k)}
    for k, v in (metadata or {}).items():
        (info if k in MINARI_INFO_KEYS else extra)[k] = v
    info = _jsonable({k: sorted(v) if isinstance(v, set) else v for k, v in info.items()})
    extra = _jsonable(extra)
    obs_space = deserialize(observation_space) or _stored_space(base.get("observation_space"), dataset.observations)
    act_space = deserialize(action_space) or _stored_space(base.get("action_space"), dataset.actions)
    env_spec = _env_spec(env_id, env_kwargs)
    if env_spec is not None:
        env_obs, env_act = _env_spaces(env_spec)
        if env_obs is None:  # registered but cannot be built here: record only its id
            env_spec = None
        obs_space = obs_space or (env_obs if env_obs is not None and fits_space(env_obs, dataset.observations) else None)
        act_space = act_space or (env_act if env_act is not None and fits_space(env_act, dataset.actions) else None)
    obs_space = obs_space or infer_observation_space(dataset.observations)
    act_space = act_space or infer_action_space(dataset.actions)
    madrep_meta = {"env_id": env_id, "env_kwargs": env_kwargs, "policy": policy, **extra}
    if dataset.extras:  # the names of the per-observation arrays, which the episode readers look for in ``infos``
        madrep_meta["extras"] = sorted(dataset.extras)

    if format == "minari":
        if flat_companion is None:
            flat_companion = _nbytes(dataset) <= FLAT_MAX_BYTES
        return _write_minari(
            dataset, dest, dataset_id, env_spec, policy, info, madrep_meta, obs_space, act_space, overwrite, progress, flat_companion
        )
    dest = Path(dest)
    if dest.is_dir():
        raise BadInput(f"{dest}: is a directory, expected a file path for format {format}")
    check_replace(dest, overwrite)
    madrep_meta.update(
        dataset_id=dataset_id, observation_space=serialize(obs_space), action_space=serialize(act_space), **info
    )
    nbytes = _nbytes(dataset)
    check_room(dest, nbytes)
    with exclusive(dest), atomic_path(dest) as tmp:
        if format == "hdf5":  # h5py may crash the interpreter on a full disk: it writes in a child
            run_in_child(lambda: _write_hdf5(dataset, tmp, madrep_meta, progress, layout), dest, nbytes)
        else:
            _write_npz(dataset, tmp, madrep_meta)
    return dest


def _nbytes(ds: Dataset) -> int:
    """The bytes of the dataset's arrays: what a file holding them, uncompressed, needs at least."""
    return int(sum(getattr(ds, k).nbytes for k in FLAT_FIELDS) + sum(v.nbytes for v in ds.extras.values()))


# --------------------------------------------------------------------------- helpers
def _as_set(v: Any) -> set[str] | None:
    """Minari wants author(s) as a set of strings; JSON gave us a list."""
    if v is None:
        return None
    return {str(v)} if isinstance(v, str) else {str(x) for x in v}


def _jsonable(obj: Any) -> Any:
    try:
        return json.loads(json.dumps(obj, default=_json_default))
    except (TypeError, ValueError) as e:
        raise BadInput(f"metadata: not JSON serialisable ({e})") from None


def _stored_space(text: Any, arr: np.ndarray):
    """The space recorded in the dataset's metadata, if it still describes ``arr``."""
    try:
        space = deserialize(text)
    except Exception:
        return None
    return space if space is not None and fits_space(space, arr) else None


def _env_spec(env_id: str | None, env_kwargs: dict):
    """The EnvSpec of ``env_id`` in gymnasium's registry with ``env_kwargs`` merged in, or None if unknown.

    madrep's own ids are there once ``madrep.envs`` is imported (it registers them), as the collectors and
    the command line do before they write; this floor imports no env."""
    if not env_id:
        return None
    import gymnasium as gym

    spec = None
    for name in (env_id, f"madrep/{env_id}"):
        try:
            spec = gym.spec(name)
            break
        except Exception:
            continue
    if spec is None:
        return None
    return dataclasses.replace(spec, kwargs={**(spec.kwargs or {}), **env_kwargs})


def _env_spaces(spec) -> tuple[Any, Any]:
    import gymnasium as gym

    from madrep.tempfiles import private_tempdir

    try:
        with private_tempdir():
            env = gym.make(spec)
    except Exception:
        return None, None
    try:
        return env.observation_space, env.action_space
    finally:
        with contextlib.suppress(Exception):
            env.close()


@contextlib.contextmanager
def _minari_datasets_path(root: Path) -> Iterator[None]:
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _default_id(path: Path) -> str:
    import re

    stem = re.sub(r"[^\w-]+", "-", path.name).strip("-") or "dataset"  # Minari ids take no dots
    return f"madrep/{stem}" if re.search(r"-v\d+$", stem) else f"madrep/{stem}-v0"


def _episodes(ds: Dataset, progress: bool, what: str) -> Any:
    from tqdm import tqdm  # not tqdm.auto (warns in notebook kernels without ipywidgets)

    return tqdm(range(ds.n_episodes), desc=what, unit="ep", disable=not progress, leave=False)


def _write_minari(ds, dest, dataset_id, env_spec, policy, info, madrep_meta, obs_space, act_space, overwrite, progress, flat) -> Path:
    """Build with ``minari.create_dataset_from_buffers`` in a hidden temporary root beside ``dest``."""
    if looks_like_id(dest) and not Path(dest).exists():
        root = minari_root().absolute()
        dataset_id = dataset_id or str(dest)
        final = root / str(dest)
    else:
        final = Path(os.path.expanduser(str(dest))).absolute()  # Minari joins relative roots twice
        dataset_id = dataset_id or _default_id(final)
        root = None
    if dataset_id is not None and not looks_like_id(dataset_id):
        raise BadInput(f"dataset_id: {dataset_id!r} is not a Minari id like 'madrep/grid-random-v0' (needs a -vN suffix)")
    check_replace(final, overwrite)
    with space_guard(final):
        final.parent.mkdir(parents=True, exist_ok=True)
    with exclusive(final):
        clean_tree(root) if root is not None else clean_dir(final.parent)  # what crashed writers left, of any id
        return _build_minari(ds, final, root, dataset_id, env_spec, policy, info, madrep_meta, obs_space, act_space, progress, flat)


def check_replace(dest: Path, overwrite: bool) -> None:
    """An existing ``dest`` is replaced only with ``overwrite`` and only when it is a dataset."""
    if not dest.exists():
        return
    if not overwrite:
        raise BadInput(f"{dest}: a dataset already exists there (pass overwrite=True / --overwrite to replace it)")
    if not is_dataset_path(dest):
        raise BadInput(f"{dest}: exists and is not a dataset; --overwrite replaces only datasets, choose another destination")


def _build_minari(ds, final, root, dataset_id, env_spec, policy, info, madrep_meta, obs_space, act_space, progress, flat) -> Path:
    """Minari builds in a hidden temporary root beside ``final``, in a child process (h5py inside Minari
    crashes the interpreter when a write meets a full disk); this process renames the result into place."""
    nbytes = _nbytes(ds)
    check_room(final, nbytes, 2 * nbytes if flat else nbytes)
    with space_guard(final):
        tmp_root = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-{os.getpid()}-", dir=final.parent))
    built = tmp_root / dataset_id
    try:
        run_in_child(lambda: _minari_files(ds, tmp_root, dataset_id, env_spec, policy, info, madrep_meta, obs_space, act_space,
                                           progress, flat), final, 2 * nbytes if flat else nbytes)
        with space_guard(final):
            if final.exists():
                old = tmp_root / ".old"
                os.replace(final, old)
                try:
                    os.replace(built, final)
                except BaseException:
                    os.replace(old, final)
                    raise
            else:
                os.replace(built, final)
            if root is not None:  # copy namespace metadata Minari made, where the real root lacks it
                parts = dataset_id.split("/")[:-1]
                for i in range(1, len(parts) + 1):
                    ns = "/".join(parts[:i])
                    src, dst = tmp_root / ns / "namespace_metadata.json", root / ns / "namespace_metadata.json"
                    if src.exists() and not dst.exists():
                        with atomic_path(dst) as tmp:
                            shutil.copyfile(src, tmp)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return final


def _minari_files(ds, tmp_root, dataset_id, env_spec, policy, info, madrep_meta, obs_space, act_space, progress, flat) -> None:
    """Write the Minari dataset ``dataset_id`` under ``tmp_root`` (with madrep's metadata and flat companion)."""
    import minari
    from minari.data_collector import EpisodeBuffer

    buffers = (EpisodeBuffer(id=e, **ds.episode(e), infos=ds.episode_extras(e) or None) for e in _episodes(ds, progress, f"writing {dataset_id}"))
    n_ep, n = ds.n_episodes, ds.n_steps
    description = info.get("description") or (
        f"{n_ep} episodes ({n} steps) of policy {policy or 'unknown'} on {madrep_meta['env_id'] or 'an unnamed environment'}, written by madrep"
    )
    with _minari_datasets_path(tmp_root), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=env_spec,
            algorithm_name=policy or "unknown",
            author=_as_set(info.get("author", "madrep")),
            author_email=_as_set(info.get("author_email")),
            code_permalink=info.get("code_permalink"),
            observation_space=obs_space,
            action_space=act_space,
            description=description,
            requirements=info.get("requirements"),
            data_format="hdf5",
            jpeg_encoding=False,
        )
    built = tmp_root / dataset_id
    meta_file = built / "data" / "metadata.json"
    saved = json.loads(meta_file.read_text())
    saved["madrep_metadata"] = madrep_meta
    if flat:
        _write_flat(ds, built / "data")
    saved["dataset_size"] = float(np.round(sum(p.stat().st_size for p in (built / "data").iterdir()) / 1e6, 1))
    meta_file.write_text(json.dumps(saved))


def _write_flat(ds: Dataset, data_dir: Path) -> None:
    """Contiguous copies of the flat arrays beside main_data.hdf5, stamped with its size and mtime.

    Opening thousands of small chunked episode datasets is what makes reading slow; this file
    holds six datasets. Minari ignores it; madrep ignores it once main_data.hdf5 changes.
    """
    import h5py

    with h5py.File(data_dir / FLAT_FILE, "w") as f:
        write_flat(f, ds)
        f.attrs["main_stamp"] = main_file_stamp(data_dir / "main_data.hdf5")
        f.attrs["fingerprint"] = ds.fingerprint()


def _write_hdf5(ds: Dataset, path: Path, madrep_meta: dict, progress: bool = False, layout: str = "flat") -> None:
    import h5py

    with h5py.File(path, "w", track_order=True) as f:
        f.attrs["madrep_metadata"] = json.dumps(madrep_meta)
        f.attrs["total_episodes"] = ds.n_episodes
        f.attrs["total_steps"] = ds.n_steps
        if layout == "flat":
            f.attrs["madrep_layout"] = FLAT_LAYOUT
            write_flat(f, ds)
            return
        for e in _episodes(ds, progress, f"writing {path.name}"):
            g = f.create_group(f"episode_{e}")
            g.attrs["id"] = e
            g.attrs["total_steps"] = int(ds.episode_lengths[e])
            for key, arr in ds.episode(e).items():
                g.create_dataset(key, data=arr)
            for key, arr in ds.episode_extras(e).items():
                g.create_dataset(f"infos/{key}", data=arr)


def _write_npz(ds: Dataset, path: Path, madrep_meta: dict) -> None:
    """OGBench rows: one per observation; each trajectory's last row has terminals=1 and a zero action; each
    ``extras`` array as it is (one row per observation: OGBench's ``qpos``, ``qvel``, ``button_states``)."""
    clash = sorted(set(ds.extras) & {"observations", "actions", "terminals", "rewards", "terminations", "truncations", "madrep_metadata"})
    if clash:
        raise BadInput(f"extras/{clash[0]}: the name of an npz field; rename it to write npz")
    rows = ds.n_steps + ds.n_episodes
    step_rows = ds.step_obs_index()
    last_rows = ds.obs_offsets[1:] - 1

    def per_row(arr: np.ndarray) -> np.ndarray:
        out = np.zeros((rows, *arr.shape[1:]), dtype=arr.dtype)
        out[step_rows] = arr
        return out

    terminals = np.zeros(rows, dtype=np.float32)
    terminals[last_rows] = 1.0
    with open(path, "wb") as fh:
        np.savez(
            fh,
            observations=ds.observations,
            actions=per_row(ds.actions),
            terminals=terminals,
            rewards=per_row(ds.rewards),
            terminations=per_row(ds.terminations),
            truncations=per_row(ds.truncations),
            **{k: np.ascontiguousarray(v) for k, v in ds.extras.items()},
            madrep_metadata=np.array(json.dumps(madrep_meta)),
        )
