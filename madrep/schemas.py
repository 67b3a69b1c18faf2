"""One schema per file madrep reads back: run files (``config.json`` and ``summary.json`` of every run
kind, ``option_graph.json``) and dataset metadata (Minari ``metadata.json``, the ``madrep_metadata`` of
HDF5 and npz files).

Each file is checked by a pydantic model before any field is used: a field of the wrong type, a
missing one the reader needs, a number out of range (negative counts, ``1e309`` = inf, ``10**30``)
gives one line ``FILE: field F: expected ..., got ...`` (:func:`check`), exit status 2 in the CLI.
Fields a model does not name are kept as they are (``extra="allow"``): runs and datasets may record
more than this version reads. Types are strict (``"5"`` is no integer, ``true`` no number).
"""
from __future__ import annotations

import json
from typing import Annotated, Any, Optional, Type

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from madrep.errors import BadInput, DatasetError, RunDirError

BIG = 2**31 - 1  # the largest count, width, step number or shape entry a file may hold
Int = Annotated[int, Field(ge=-(2**63), le=2**63 - 1)]
Count = Annotated[int, Field(ge=0, le=2**62)]
Positive = Annotated[int, Field(ge=1, le=BIG)]
Width = Annotated[int, Field(ge=1, le=1 << 16)]  # layer widths and embedding dimensions
Number = Annotated[float, Field(allow_inf_nan=False)]
PositiveNumber = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Shape = list[Annotated[int, Field(ge=1, le=1 << 24)]]
Hidden = Annotated[list[Width], Field(min_length=1)] | Width  # widths, or (older runs) one width and ``layers``
Sha256s = dict[str, str]


class Schema(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)


# --------------------------------------------------------------------------- run files: config.json
class DatasetRecord(Schema):
    """What a run records about its dataset (:func:`madrep.runs.dataset_record`)."""

    fingerprint: Optional[str] = None
    source: Optional[str] = None
    n_episodes: Optional[Count] = None
    n_steps: Optional[Count] = None
    obs_shape: Optional[Shape] = None
    obs_dtype: Optional[str] = None
    action_shape: Optional[Shape] = None
    action_dtype: Optional[str] = None
    env_id: Optional[str] = None


class EmbeddingRef(Schema):
    """The embedding run another run was built on: its path and weights sha256."""

    path: str
    weights_sha256: Sha256s


class ActionSpecRecord(Schema):
    discrete: bool
    n: Optional[Count] = None
    low: Optional[list[Number]] = None
    high: Optional[list[Number]] = None


class RunConfig(Schema):
    """Every run's config.json (:meth:`madrep.runs.RunDir.create`)."""

    kind: str
    config: dict[str, Any] = {}
    seed: Optional[Int] = None
    dataset: Optional[DatasetRecord] = None
    command: Optional[str] = None
    versions: Optional[dict[str, str]] = None
    created: Optional[str] = None
    env_kwargs: Optional[dict[str, Any]] = None


class EmbeddingArch(Schema):
    obs_shape: Shape
    obs_dtype: Optional[str] = None
    encoder: str  # mlp | pca | a frame network (madrep.models.encoders.FRAME_ENCODERS; an unknown name: malformed run)
    augment: Optional[str] = None
    pca_dim: Optional[Width] = None
    dim: Width
    hidden: Hidden
    layers: Optional[Annotated[int, Field(ge=1, le=64)]] = None
    bins: Annotated[int, Field(ge=0, le=1 << 12)] = 0
    head: str
    head_groups: Optional[Width] = None
    head_alpha: Optional[Number] = None
    live: Optional[list[bool]] = None
    scale: Optional[Number] = None


class EmbeddingRunConfig(RunConfig):
    arch: EmbeddingArch
    objective_resolved: Optional[str] = None
    input_stats: Optional[dict[str, list[Number]]] = None


class DynamicsArch(Schema):
    hidden: Hidden
    layers: Optional[Annotated[int, Field(ge=1, le=64)]] = None
    activation: str = "silu"  # runs written before the option were SiLU


class DynamicsRunConfig(RunConfig):
    action_spec: ActionSpecRecord
    latent_dim: Width
    obs_shape: Shape = []
    arch: DynamicsArch
    embedding: EmbeddingRef


class GCSLArch(Schema):
    hidden: list[Width]
    obs_dim: Positive
    horizon: Positive
    encoder: Optional[str] = None  # mlp | a frame network; runs that record none are mlp
    augment: Optional[str] = None
    obs_shape: Optional[Shape] = None


class GCSLRunConfig(RunConfig):
    action_spec: ActionSpecRecord
    obs_shape: Shape = []
    tvp: bool
    arch: GCSLArch


class CompressionArch(Schema):
    obs_shape: Shape
    encoder: str  # mlp | a frame network (madrep.models.encoders.FRAME_ENCODERS)
    augment: Optional[str] = None
    n_regions: Annotated[int, Field(ge=1, le=1 << 16)]
    hidden: Hidden
    layers: Optional[Annotated[int, Field(ge=1, le=64)]] = None
    bins: Annotated[int, Field(ge=0, le=1 << 12)] = 0
    batchnorm: bool = False
    live: Optional[list[bool]] = None


class CompressionRunConfig(RunConfig):
    arch: CompressionArch


class PartitionRunConfig(RunConfig):
    method: Optional[str] = None
    embedding: EmbeddingRef
    obs_shape: Optional[Shape] = None


class AgentOptions(Schema):
    agent: str
    seed: Int
    steps: Count
    controllability: Optional[bool] = None
    transfer: Optional[str] = None


class AgentRunConfig(RunConfig):
    config: AgentOptions
    env_id: str


CONFIGS: dict[str, Type[RunConfig]] = {
    "embedding": EmbeddingRunConfig, "dynamics": DynamicsRunConfig, "gcsl": GCSLRunConfig,
    "compression": CompressionRunConfig, "partition": PartitionRunConfig, "agent": AgentRunConfig,
}


# --------------------------------------------------------------------------- run files: summary.json
class Summary(Schema):
    """Every run's summary.json: final metrics and the sha256 of each weights file."""

    weights_sha256: Optional[Sha256s] = None


class EmbeddingSummary(Summary):
    distance_cap: Optional[PositiveNumber] = None


class AgentSummary(Summary):
    greedy_return: Optional[Number] = None
    greedy_length: Optional[Annotated[float, Field(ge=0, allow_inf_nan=False)]] = None
    shortest_path_length: Optional[Count] = None
    wall_s: Optional[Annotated[float, Field(ge=0, allow_inf_nan=False)]] = None
    env_steps_per_s: Optional[Annotated[float, Field(ge=0, allow_inf_nan=False)]] = None


SUMMARIES: dict[str, Type[Summary]] = {"embedding": EmbeddingSummary, "agent": AgentSummary}


# --------------------------------------------------------------------------- run files: option_graph.json
class GraphOption(Schema):
    id: Count
    kind: Optional[str] = None
    outcomes: Optional[dict[str, Count]] = None


class OptionGraph(Schema):
    """An agent run's option_graph.json: the discovered regions, options and edges."""

    regions: list[dict[str, Any]]
    options: list[GraphOption]
    edges: list[Any] = []


# --------------------------------------------------------------------------- dataset metadata
class DatasetMetadata(Schema):
    """``madrep_metadata``: what madrep records in every dataset it writes (HDF5 attribute, npz array,
    Minari metadata.json entry)."""

    env_id: Optional[str] = None
    env_kwargs: Optional[dict[str, Any]] = None
    policy: Optional[str] = None
    dataset_id: Optional[str] = None
    observation_space: Optional[str] = None
    action_space: Optional[str] = None
    jpeg_encoding: Optional[bool] = None
    description: Optional[str] = None
    obs_keys: Optional[list[str]] = None


class EnvSpecRecord(Schema):
    """The ``env_spec`` JSON text inside Minari's metadata.json (gymnasium's ``EnvSpec.to_json``)."""

    id: Optional[str] = None
    kwargs: Optional[dict[str, Any]] = None


class MinariMetadata(Schema):
    """The fields of a Minari dataset's ``data/metadata.json`` that madrep reads."""

    data_format: str = "hdf5"
    dataset_id: Optional[str] = None
    env_spec: Optional[str] = None
    algorithm_name: Optional[str] = None
    observation_space: Optional[str] = None
    action_space: Optional[str] = None
    total_steps: Optional[Count] = None
    total_episodes: Optional[Count] = None
    jpeg_encoding: Optional[bool] = None
    author: Optional[str | list[str]] = None
    author_email: Optional[str | list[str]] = None
    code_permalink: Optional[str] = None
    description: Optional[str] = None
    minari_version: Optional[str] = None
    madrep_metadata: Optional[DatasetMetadata] = None


# --------------------------------------------------------------------------- checking
_EXPECTED = {
    "dict_type": "an object", "model_type": "an object", "model_attributes_type": "an object", "list_type": "a list",
    "string_type": "a string", "int_type": "an integer", "float_type": "a number", "bool_type": "true or false",
    "finite_number": "a finite number", "none_required": "null", "int_from_float": "an integer",
}


def _describe(value: Any) -> str:
    """A JSON value in a few characters: ``"abc"``, ``1e+30``, ``an object``, ``a list of 3``."""
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**12:
        return f"{float(value):.3g}"
    text = json.dumps(value, default=str)
    return text if len(text) <= 40 else text[:37] + "..."


def _expected(err: dict[str, Any]) -> str:
    t, ctx = err["type"], err.get("ctx") or {}
    if t in _EXPECTED:
        return _EXPECTED[t]
    if t in ("greater_than_equal", "greater_than", "less_than_equal", "less_than"):
        op = {"greater_than_equal": ">=", "greater_than": ">", "less_than_equal": "<=", "less_than": "<"}[t]
        bound = next(iter(ctx.values()))
        return f"a number {op} {bound if abs(bound) < 10**12 else f'{float(bound):.3g}'}"
    if t == "literal_error":
        return f"one of {ctx.get('expected')}"
    if t == "too_short":
        return f"at least {ctx.get('min_length')} entries"
    return str(err.get("msg", t)).lower()


def _field(loc: tuple, data: Any) -> tuple[str, Any, bool]:
    """The dotted field name of a pydantic error location (union branch tags dropped), the value found
    there and whether it is there at all."""
    names, node, found = [], data, True
    for part in loc:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        elif isinstance(part, str) and (not isinstance(node, dict) or "[" in part or part in ("str", "int", "float", "bool")):
            continue  # a union branch (``list[...]``, ``int``, ``function-after[...]``)
        else:
            names.append(str(part))
            found = False
            break
        names.append(str(part))
    return ".".join(names) or "(top level)", node, found


def check(model: Type[Schema], data: Any, where: Any, error: Type[BadInput] = RunDirError) -> Schema:
    """``model`` validated from ``data`` (parsed JSON of the file ``where``), or one-line ``error``:
    ``FILE: field F: expected ..., got ...`` (the first wrong field; for a union, every branch's expectation)."""
    if not isinstance(data, dict):
        raise error(f"{where}: expected a JSON object, got {_describe(data)}")
    try:
        return model.model_validate(data)
    except ValidationError as e:
        errors = e.errors(include_url=False)
        name, value, found = _field(errors[0]["loc"], data)
        if not found or errors[0]["type"] == "missing":
            raise error(f"{where}: field {name}: missing") from None
        same = [x for x in errors if _field(x["loc"], data)[0] == name]
        wants = list(dict.fromkeys(_expected(x) for x in same))
        raise error(f"{where}: field {name}: expected {' or '.join(wants)}, got {_describe(value)}") from None


def check_run_config(data: Any, where: Any) -> RunConfig:
    """config.json of a run, by its ``kind`` (an unknown kind is checked as any run)."""
    base = check(RunConfig, data, where)
    return check(CONFIGS[base.kind], data, where) if base.kind in CONFIGS else base


def check_summary(data: Any, where: Any, kind: str | None) -> dict[str, Any]:
    """summary.json of a run of ``kind``, checked; returned as the dict it was."""
    check(SUMMARIES.get(kind or "", Summary), data, where)
    return data


def check_dataset_metadata(data: Any, where: Any) -> dict[str, Any]:
    """``madrep_metadata`` of a dataset file, checked; returned as the dict it was."""
    check(DatasetMetadata, data, where, DatasetError)
    return data
