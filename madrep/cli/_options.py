"""Option parsing shared by the command modules."""
from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import types
import typing
from typing import Annotated, Any, Callable, Optional

import typer

from madrep.config import BARE_WIDTH_DEPTH, DEVICE_HELP, field_default, field_help, word_of
from madrep.errors import BadInput


def json_object(text: Optional[str], option: str) -> dict:
    """Parse a JSON-object option such as ``--env-kwargs``; BadInput naming the option otherwise."""
    if text is None:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise BadInput(f"{option}: not valid JSON ({e.msg} at character {e.pos})") from None
    if not isinstance(value, dict):
        raise BadInput(f"{option}: expected a JSON object like '{{\"random_start\": true}}', got {text!r}")
    return value


# --------------------------------------------------------------------------- deprecated spellings
def _invoke(fn: Callable, **kwargs: Any) -> Any:
    """Call a command's own function with its resolved options (the one place tests/test_vocabulary.py
    watches to compare a deprecated spelling's values with the new spelling's)."""
    return fn(**kwargs)


def warn_deprecated(old: str, new: str) -> None:
    """The one stderr line of a deprecated spelling: ``madrep: warning: --batch is deprecated, use --batch-size``."""
    import sys

    print(f"madrep: warning: {old} is deprecated, use {new}", file=sys.stderr)


def _alias_params(name: str, old: tuple[str, ...], annotation: Any) -> list[inspect.Parameter]:
    """One hidden option per deprecated flag of parameter ``name`` (``--no-x`` halves of ``--x/--no-x`` kept)."""
    tp = annotation if typing.get_origin(annotation) in (typing.Union, types.UnionType) else Optional[annotation]
    return [inspect.Parameter(f"{name}__old{i}", inspect.Parameter.KEYWORD_ONLY, annotation=tp,
                              default=typer.Option(None, flag, hidden=True, show_default=False))
            for i, flag in enumerate(old)]


def _take_aliases(kwargs: dict[str, Any], name: str, old: tuple[str, ...], new: str, warn: bool = True) -> Optional[str]:
    """Move the value of a used deprecated flag of ``name`` into ``kwargs[name]``, warning once (unless
    ``warn`` is False: the caller warns); returns the deprecated flag used, if any."""
    used = None
    for i, flag in enumerate(old):
        value = kwargs.pop(f"{name}__old{i}", None)
        if value is not None:
            used = flag.split("/")[0]
            if warn:
                warn_deprecated(used, new)
            kwargs[name] = value
    return used


def deprecated_flags(**old: tuple[str, ...]) -> Callable[[Callable], Callable]:
    """Give plain typer options of a command old spellings, e.g. ``@deprecated_flags(distance_threshold=("--threshold", "-t"))``
    on a command whose ``distance_threshold`` option is ``--distance-threshold``: the old flags are hidden from --help,
    work as the new one and print one :func:`warn_deprecated` line each time they are used."""
    def deco(fn: Callable) -> Callable:
        sig = inspect.signature(fn, eval_str=True)
        new_flags: dict[str, str] = {}
        extra: list[inspect.Parameter] = []
        for name, flags in old.items():
            p = sig.parameters[name]
            info = next((m for m in getattr(p.annotation, "__metadata__", ()) if isinstance(m, typer.models.OptionInfo)), p.default)
            decls = getattr(info, "param_decls", None) or ("--" + name.replace("_", "-"),)
            new_flags[name] = decls[0].split("/")[0]
            base = typing.get_args(p.annotation)[0] if hasattr(p.annotation, "__metadata__") else p.annotation
            extra += _alias_params(name, flags, base)

        @functools.wraps(fn)
        def command(**kwargs: Any) -> Any:
            for name, flags in old.items():
                _take_aliases(kwargs, name, flags, new_flags[name])
            return _invoke(fn, **kwargs)

        command._madrep_wrapper = True  # type: ignore[attr-defined]
        params = [p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in sig.parameters.values()] + extra
        command.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
        command.__annotations__ = {p.name: p.annotation for p in params}
        del command.__wrapped__  # typer must read the signature above, not fn's
        return command

    return deco


# --------------------------------------------------------------------------- options from configs
def _cli_type(tp: Any) -> tuple[Any, Callable[[Any], Any]]:
    """(the type typer parses, a converter to the config's type) for a config field's annotation."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        inner = next(a for a in args if a is not type(None))
        t, conv = _cli_type(inner)
        return Optional[t], (lambda v: None if v is None else conv(v))
    if origin is tuple:
        def parse(v: Any) -> tuple:
            try:
                return tuple(args[0](x) for x in str(v).split(",") if x.strip())
            except ValueError:
                raise BadInput(f"expected comma-separated {args[0].__name__} values, got {v!r}") from None
        return str, parse
    if origin is dict or tp is dict:
        return Optional[str], (lambda v: v)
    return tp, (lambda v: v)


def _word_type(f: dataclasses.Field, tp: Any, flag: str) -> tuple[Any, Callable[[Any], Any]]:
    """A field with ``words`` (``auto``, ``none``) takes text: a word gives its value; a bare value equal
    to a word's value (``--lr 0`` for ``--lr auto``) still works, with a deprecation line."""
    words: dict[str, Any] = f.metadata["words"]
    base = next((a for a in typing.get_args(tp) if a is not type(None)), tp) if typing.get_origin(tp) else tp

    def parse(text: Any, spelled: Optional[str] = None) -> Any:
        """``spelled``: the deprecated flag the user wrote instead of ``flag`` (one warning line for both)."""
        value = None if text is None else words[text] if text in words else None
        if text is not None and text not in words:
            try:
                value = base(text)
            except (TypeError, ValueError):
                article = "an" if base.__name__[0] in "aeiou" else "a"
                raise BadInput(f"{flag}: expected {' | '.join(words)} or {article} {base.__name__}, got {text!r}") from None
            word = next((w for w, v in words.items() if type(v) is type(value) and v == value), None)
            if word is not None:
                warn_deprecated(f"{spelled or flag} {text if text != '' else repr(text)}", f"{flag} {word}")
                return value
        if spelled:
            warn_deprecated(spelled, flag)
        return value

    return (Optional[str] if typing.get_origin(tp) else str), parse


def _widths_with_depth(text: Optional[str], depth: Optional[int], default: Optional[str], flag: str,
                       old_depth: Optional[str]) -> Optional[str]:
    """``--hidden W [--layers N]`` (one width, repeated): the deprecated form of ``--hidden W,W,...``.
    One bare width means two layers in every command (``--hidden 256`` = ``256,256``, with a
    deprecation line); a one-layer network is ``--hidden 256,``."""
    if text is None or (depth is None and ("," in str(text) or text == default)):
        return text
    widths = [w.strip() for w in str(text).split(",") if w.strip()]
    if not all(w.isdigit() and int(w) >= 1 for w in widths):
        return text  # a bad width: the field's own check gives the one error line, no deprecation line first
    if len(set(widths)) != 1:
        raise BadInput(f"{old_depth}: repeats one width; give each layer's width with {flag} alone, e.g. {flag} {text}")
    n = BARE_WIDTH_DEPTH if depth is None else depth
    if n < 1:
        raise BadInput(f"{old_depth}: must be at least 1, got {n}")
    new = ",".join(widths[:1] * n)
    old = (f"{flag} {text} " if text != default or depth is None else "") + (f"{old_depth} {depth}" if depth is not None else "")
    warn_deprecated(old.strip(), f"{flag} {new}" + (f" (one layer: {flag} {widths[0]},)" if depth is None else ""))
    return new


def config_options(cls: type, *, skip: tuple[str, ...] = (), defaults: dict[str, Any] | None = None,
                   param: str = "config") -> Callable[[Callable], Callable]:
    """Decorate a command ``fn(..., config)``: typer sees fn's own parameters (less ``config``) and one
    option per field of the config dataclass ``cls`` (its default and help written once, in the
    config); the command receives ``config=cls(**options)``. ``skip`` leaves fields out (they keep
    their default, or the command sets them); ``defaults`` overrides a field's default here only
    (``...``: a required option); ``param`` names the parameter that receives the config (stack
    decorators with distinct ``param`` for a command that takes two configs).

    A field's ``old`` spellings (``madrep.config.option``) become hidden options that warn once and
    act as the new flag; its ``words`` (``auto``, ``none``) are accepted and shown as the default;
    its ``old_depth`` flag (``--layers``) repeats one width of a comma-separated widths field, and a bare
    ``--hidden W`` means ``W,W`` in every command (:func:`_widths_with_depth`).
    """
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.metadata.get("cli", True) and f.name not in skip]
    converters: dict[str, Callable[[Any], Any]] = {}
    olds: dict[str, tuple[tuple[str, ...], str]] = {}
    depths: dict[str, tuple[str, str, str]] = {}
    worded = {f.name for f in fields if f.metadata.get("words")}
    extra: list[inspect.Parameter] = []
    for f in fields:
        flag = f.metadata.get("flag") or "--" + f.name.replace("_", "-")  # also madrep.config.flag_of
        decls = (flag,) if isinstance(flag, str) else tuple(flag)
        main_flag = decls[0].split("/")[0]
        if f.metadata.get("words"):
            t, conv = _word_type(f, hints[f.name], main_flag)
        else:
            t, conv = _cli_type(hints[f.name])
        converters[f.name] = conv
        default = (defaults or {}).get(f.name, field_default(f))
        if isinstance(default, tuple):
            default = ",".join(map(str, default))
        default = word_of(f, default) if f.metadata.get("words") else default
        info = typer.Option(default, *decls, help=field_help(f), show_default=default not in (None, "", ...))
        extra.append(inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=info, annotation=t))
        if f.metadata.get("old"):
            olds[f.name] = (f.metadata["old"], main_flag)
            extra += _alias_params(f.name, f.metadata["old"], t)
        if main_flag == "--hidden" and not f.metadata.get("old_depth"):  # one meaning of a bare width everywhere
            depths[f.name] = (None, None if default is None else str(default), main_flag)
        if f.metadata.get("old_depth"):
            depths[f.name] = (f.metadata["old_depth"], str(default), main_flag)
            extra.append(inspect.Parameter(f"{f.name}__depth", inspect.Parameter.KEYWORD_ONLY, annotation=Optional[int],
                                           default=typer.Option(None, f.metadata["old_depth"], hidden=True, show_default=False)))

    def deco(fn: Callable) -> Callable:
        sig = inspect.signature(fn, eval_str=True)
        own = [p for name, p in sig.parameters.items() if name != param]
        names = {f.name for f in fields}

        @functools.wraps(fn)
        def command(**kwargs: Any) -> Any:
            spelled = {name: _take_aliases(kwargs, name, old, new, warn=name not in worded) for name, (old, new) in olds.items()}
            for name, (old_depth, default, flag) in depths.items():
                depth = kwargs.pop(f"{name}__depth") if old_depth else None
                kwargs[name] = _widths_with_depth(kwargs[name], depth, default, flag, old_depth)
            values = {k: converters[k](kwargs.pop(k), spelled.get(k)) if k in worded else converters[k](kwargs.pop(k))
                      for k in list(kwargs) if k in names}
            return _invoke(fn, **kwargs, **{param: cls(**values)})

        command._madrep_wrapper = True  # type: ignore[attr-defined]
        params = [p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in own] + extra
        command.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
        command.__annotations__ = {p.name: p.annotation for p in params}
        del command.__wrapped__  # typer must read the signature above, not fn's
        return command

    return deco


DATASET_HELP = ("Dataset: a Minari id (looked up under $MINARI_DATASETS_PATH), a Minari dataset directory, "
                "an HDF5 file (madrep's flat layout or Minari's episode layout), or an OGBench .npz file.")
OUT_HELP = "Run directory to write (config.json, metrics.csv, model.safetensors, summary.json)."
OVERWRITE_HELP = "Replace an existing run in --out (default: refuse)."
QUIET_HELP = "No progress bar (also off when stderr is not a terminal)."

def check_destination(path: Optional[str], option: str = "--out", *, directory: bool = True) -> Optional[str]:
    """BadInput for a destination that cannot be written: a file where a folder is wanted (or the
    reverse), a name longer than the file system allows, a parent that is a file."""
    if path is None:
        return None
    import os
    from pathlib import Path

    p = Path(path).expanduser()
    for part in p.parts:
        if len(os.fsencode(part)) > 255:
            raise BadInput(f"{option} {path}: a path component is longer than 255 bytes")
    if directory and p.exists() and not p.is_dir():
        raise BadInput(f"{option} {path}: is an existing file, expected a directory")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise BadInput(f"{option} {path}: {parent} is a file, not a directory")
            break
    return path


def _report_callback(value: Optional[str]) -> Optional[str]:
    if value is not None:
        from madrep.atomic import check_report_path

        check_destination(value, "--report", directory=False)
        check_report_path(value)
    return value


# Options that several commands take, declared once: `out: Out`, `quiet: Quiet = False`, ...
DatasetArg = Annotated[str, typer.Argument(help=DATASET_HELP, show_default=False)]
Out = Annotated[str, typer.Option("--out", help=OUT_HELP, show_default=False, callback=lambda v: check_destination(v))]
Overwrite = Annotated[bool, typer.Option("--overwrite", help=OVERWRITE_HELP)]
RESUME_HELP = "Continue an unfinished run in --out from its checkpoint (same options required)."
Resume = Annotated[bool, typer.Option("--resume", help=RESUME_HELP)]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help=QUIET_HELP)]
# commands with no long work take -q too, so that a script can pass it to every command
NoProgress = Annotated[bool, typer.Option("--quiet", "-q", help="Accepted on every command; this one draws no progress bar.")]
EnvKwargs = Annotated[Optional[str], typer.Option("--env-kwargs", help="JSON object of keyword arguments for the env, e.g. '{\"random_start\": true}'. Default: none.")]
Device = Annotated[str, typer.Option("--device", help=DEVICE_HELP)]  # commands without a config dataclass
Report = Annotated[Optional[str], typer.Option("--report", help="Also write the figures as flat JSON to this path. Default: none.",
                                               callback=_report_callback)]


def check_plots(value: Optional[str]) -> Optional[str]:
    """typer callback of every ``--plots DIR``: a directory, not a file."""
    return check_destination(value, "--plots")


def trainer_command(app: typer.Typer, name: str, cls: type, train: str, describe: str, doc: str,
                    defaults: dict[str, Any] | None = None) -> None:
    """Register ``madrep NAME DATASET --out RUN [--resume] [options of cls]``: load the dataset, call ``train``
    (``"module:function"``, imported when the command runs), print ``describe(summary)``."""
    import importlib

    def resolve(target: str) -> Callable:
        module, fn = target.split(":")
        return getattr(importlib.import_module(module), fn)

    def command(dataset: DatasetArg, out: Out, resume: Resume = False, overwrite: Overwrite = False, quiet: Quiet = False,
                config: Any = None) -> None:
        from madrep.data import load_dataset

        run = resolve(train)(load_dataset(dataset), out, config, resume=resume, overwrite=overwrite, progress=progress_bar(quiet))
        if not is_main_process():
            return
        typer.echo(resolve(describe)(run.read_summary()))
        typer.echo(f"wrote {out}")

    command.__doc__ = doc
    command.__name__ = command.__qualname__ = name.replace("-", "_") + "_cmd"
    app.command(name)(config_options(cls, defaults=defaults)(command))


def is_main_process() -> bool:
    """False in torchrun's ranks > 0 (they train but print nothing)."""
    import os

    return os.environ.get("RANK", "0") in ("", "0")


def progress_bar(quiet: bool) -> bool:
    """Whether to draw a progress bar: not with --quiet, nor when stderr is not a terminal."""
    import sys

    return not quiet and sys.stderr.isatty()
