"""Config dataclasses with their help text: each option's default and meaning are written once.

A config field is declared with :func:`option`; its help is the field's docstring. The command
line generates its options from these fields (``madrep.cli._options.config_options``), and the
run directory records ``asdict(config)``::

    @dataclass
    class MyConfig:
        steps: int = option(3000, "Gradient steps.")
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, field
from typing import Any

from madrep.errors import BadInput


def option(default: Any, help: str, *, flag: str | tuple[str, ...] | None = None, old: tuple[str, ...] = (),
           words: dict[str, Any] | None = None, old_depth: str | None = None, cli: bool = True, minimum: float | None = None,
           below: float | None = None, maximum: float | None = None, choices: Any = None) -> Any:
    """A config field: its default, its help (the field's docstring) and how the CLI shows it.

    ``flag``: the option's name on the command line (default ``--field-name``); ``old``: deprecated
    spellings of that flag, e.g. ``("--batch",)``: hidden from --help, they still work and print one
    warning line (``madrep.cli._options.config_options``); ``words``: command-line words for special
    values, e.g. ``{"auto": 0.0}`` (``--lr auto`` stores 0.0; the bare value ``--lr 0`` still works,
    with a warning); ``old_depth`` (a comma-separated widths field): the deprecated flag that gave the
    number of layers of one repeated width (``--hidden 256 --layers 3`` = ``--hidden 256,256,256``);
    ``cli=False``: not a command-line option; ``minimum``: smallest valid value, ``below``: values
    must be smaller, ``maximum``: largest valid value (all checked by :func:`check_config`);
    ``choices``: valid values (a sequence, or a zero-argument callable returning one).
    """
    meta = {"help": help, "flag": flag, "old": tuple(old), "words": dict(words or {}), "old_depth": old_depth, "cli": cli,
            "minimum": minimum, "below": below, "maximum": maximum, "choices": choices}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: type(d)(d), metadata=meta)
    return field(default=default, metadata=meta)


DEVICE_HELP = ("Where the networks run: auto (CUDA when present, else CPU) | cpu | cuda | cuda:N. Samplers stay numpy on "
               "the CPU and only the gathered batch moves (pinned on CUDA); weights are saved device-free. "
               "--threads keeps its CPU meaning.")
AMP_HELP = ("Automatic mixed precision (bfloat16 autocast) on CUDA; refused on the CPU. Off by default "
            "(its effect on a GPU is unmeasured).")


SEED_HELP = "Seed: same seed, same result on CPU."
THREADS_HELP = "torch CPU threads (1: fastest for small MLPs)."
FORCE_HELP = ("Evaluate a run made on another environment than --env (its dataset's env id, or an agent run's); "
              "the observation shapes must match all the same.")
WORLD_SIZE_HELP = "Processes training together (set by torchrun's WORLD_SIZE; recorded, not an option)."


# The fields every trainer shares, declared here once: ``seed: int = seed_option()``, ``threads: int = threads_option()``,
# ``device: str = device_option()``, ``amp: bool = amp_option()``, ``world_size: int = world_size_option()``.
def seed_option(help: str = SEED_HELP) -> Any:
    """The ``--seed`` field (default 0); ``help`` says what the seed drives where a config needs more."""
    return option(0, help)


def threads_option() -> Any:
    """The ``--threads`` field: torch CPU threads (``madrep.runs.set_threads``)."""
    return option(1, THREADS_HELP, minimum=1)


def world_size_option() -> Any:
    """The ``world_size`` field of the trainers: recorded from torchrun's WORLD_SIZE, not a command-line option."""
    return option(1, WORLD_SIZE_HELP, cli=False)


def device_option() -> Any:
    """The ``--device`` field of every trainer and network evaluator config: default and help written here once
    (resolved and checked by ``madrep.device.resolve_device``)."""
    return option("auto", DEVICE_HELP)


def force_option() -> Any:
    """The ``--force`` field of every evaluator that takes a run and an --env (the rule: ``madrep.load.check_env``)."""
    return option(False, FORCE_HELP)


def amp_option() -> Any:
    """The ``--amp`` field of the trainers' configs (CUDA only; ``madrep.device.check_amp``)."""
    return option(False, AMP_HELP)


BARE_WIDTH_DEPTH = 2  # one bare width (``hidden=128``, ``--hidden 128``) is that width repeated this often, everywhere


def as_widths(value: Any, depth: int = BARE_WIDTH_DEPTH) -> tuple[int, ...]:
    """A ``hidden`` field's value as its tuple of widths. One int is the older form, one width repeated
    ``depth`` times (``hidden=128`` = ``(128, 128)``): accepted with a DeprecationWarning."""
    if isinstance(value, int) and not isinstance(value, bool):
        import warnings

        warnings.warn(f"hidden={value} is deprecated, use hidden={(value,) * depth}", DeprecationWarning, stacklevel=4)
        return (value,) * depth
    return tuple(value)


def config_fields(cls: type) -> list[dataclasses.Field]:
    return list(dataclasses.fields(cls))


def field_help(f: dataclasses.Field) -> str:
    return str(f.metadata.get("help", ""))


def field_default(f: dataclasses.Field) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return MISSING


def word_of(f: dataclasses.Field, value: Any) -> Any:
    """The command-line word of a field's special value (``auto`` for the 0.0 of ``--lr``), else the value."""
    for word, v in f.metadata.get("words", {}).items():
        if type(v) is type(value) and v == value:
            return word
    return value


def flag_of(f: dataclasses.Field) -> str:
    """The command-line option of a config field (``--steps``; ``--regions`` where the field says so)."""
    flag = f.metadata.get("flag") or "--" + f.name.replace("_", "-")
    return (flag if isinstance(flag, str) else flag[0]).split("/")[0]


def check_config(config: Any) -> None:
    """BadInput (one line naming the option) for a value below its ``minimum``, not below its ``below``,
    above its ``maximum``, outside its ``choices``, or a float that is not finite."""
    for f in dataclasses.fields(config):
        v, name = getattr(config, f.name), flag_of(f)
        if word_of(f, v) is not v:  # a special value spelled by a word (auto, none) is valid by definition
            continue
        if isinstance(v, float) and not math.isfinite(v):
            raise BadInput(f"{name}: must be a finite number, got {v}")
        lo = f.metadata.get("minimum")
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        if lo is not None and number and v < lo:
            raise BadInput(f"{name}: must be at least {lo:g}, got {v}")
        if lo is not None and isinstance(v, tuple) and (not v or min(v) < lo):
            raise BadInput(f"{name}: every value must be at least {lo:g}, got {','.join(map(str, v)) or 'none'}")
        hi = f.metadata.get("below")
        if hi is not None and number and v >= hi:
            raise BadInput(f"{name}: must be below {hi:g}, got {v}")
        top = f.metadata.get("maximum")
        if top is not None and number and v > top:
            raise BadInput(f"{name}: must be at most {top:g}, got {v}")
        choices = f.metadata.get("choices")
        if choices is not None:
            allowed = list(choices() if callable(choices) else choices)
            if v not in allowed:
                shown = ", ".join(str(word_of(f, a)) if word_of(f, a) != "" else "''" for a in allowed)
                raise BadInput(f"{name}: unknown {v!r} (choose from {shown or '-'})")


def from_dict(cls: type, values: dict[str, Any]) -> Any:
    """Build ``cls`` from a dict (e.g. a run's recorded config), ignoring unknown keys. A config recorded
    with one ``hidden`` width and ``layers`` (before ``hidden`` held widths) gets ``hidden = (width,) * layers``."""
    names = {f.name for f in dataclasses.fields(cls)}
    if isinstance(values.get("hidden"), int) and isinstance(values.get("layers"), int) and "layers" not in names:
        values = {**values, "hidden": (values["hidden"],) * values["layers"]}
    return cls(**{k: v for k, v in values.items() if k in names})
