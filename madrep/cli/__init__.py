"""The ``madrep`` command line: a thin typer layer over importable functions.

Each command family lives in its own module here and registers on ``app`` / ``eval_app`` /
``datasets_app``; commands only parse options and call ``collect(...)``, ``train(...)``,
``evaluate(...)``. Bad input (:class:`madrep.errors.BadInput`) becomes one line on stderr and
exit status 2.
"""
from __future__ import annotations

import sys
from typing import Any, Iterator

import typer

app = typer.Typer(
    name="madrep",
    help="Offline representation learning for (hierarchical) RL: collect trajectory datasets, learn "
    "Minimum Action Distance embeddings, plan to goals, partition state spaces, find bottlenecks.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)
eval_app = typer.Typer(help="Evaluate saved run directories (metrics table, --report JSON, plots).", no_args_is_help=True)
datasets_app = typer.Typer(help="Inspect and validate trajectory datasets.", no_args_is_help=True)
app.add_typer(eval_app, name="eval")
app.add_typer(datasets_app, name="datasets")


def _register() -> None:
    """Import the command modules (each registers its commands on the apps above)."""
    import importlib
    import pkgutil

    for mod in pkgutil.iter_modules(__path__):
        if not mod.name.startswith("_"):
            importlib.import_module(f"{__name__}.{mod.name}")


def command_tree() -> list[tuple[tuple[str, ...], Any]]:
    """(path, click command) of ``madrep`` itself (path ``()``) and of every visible group and command below it,
    depth first, names sorted: ``("eval", "mad")``. What ``--help`` lists, for the docs and the tests."""
    import typer.main

    _register()

    def walk(cmd: Any, path: tuple[str, ...]) -> Iterator[tuple[tuple[str, ...], Any]]:
        yield path, cmd
        subs = getattr(cmd, "commands", None) or {}
        for name in sorted(subs):
            if not getattr(subs[name], "hidden", False):
                yield from walk(subs[name], (*path, name))

    return list(walk(typer.main.get_command(app), ()))


def leaf_commands() -> dict[str, Any]:
    """Every command that runs (no subcommands), by its name: ``{"eval mad": command, ...}``."""
    return {" ".join(path): cmd for path, cmd in command_tree() if not getattr(cmd, "commands", None)}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``madrep`` console script."""
    from madrep.errors import BadInput
    from madrep.space import out_of_space  # a full disk: the runs being written are dealt with first
    from madrep.stopping import Stopped

    try:
        _register()
        rv = app(args=argv, standalone_mode=False)
        if rv == 130:  # typer turns KeyboardInterrupt into Exit(130) and returns its code
            raise KeyboardInterrupt
    except BadInput as e:
        print(f"madrep: error: {out_of_space(e) or e}", file=sys.stderr)
        return 2
    except Stopped as e:  # a signal: the run wrote its checkpoint (madrep.stopping)
        print(f"madrep: {e}", file=sys.stderr)
        return e.exit_code
    except OSError as e:  # a destination or input the file system refuses (permission, name too long, ...)
        full = out_of_space(e)
        if full is not None:
            print(f"madrep: error: {full}", file=sys.stderr)
            return 2
        if e.filename is None:
            raise
        print(f"madrep: error: {e.filename}: {e.strerror or type(e).__name__}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("madrep: interrupted", file=sys.stderr)
        return 130
    except SystemExit as e:  # typer/click exits (--help, usage errors)
        return int(e.code or 0) if isinstance(e.code, int) else 0
    except Exception as e:  # click usage errors
        try:  # typer >= 0.2x vendors its own click (no Abort class), whether or not click is installed too
            from typer._click.exceptions import ClickException

            Abort = ()  # type: ignore[assignment]
        except ImportError:
            from click.exceptions import Abort, ClickException
        if isinstance(e, ClickException):
            msg = " ".join(e.format_message().split())
            names, ctx = [], getattr(e, "ctx", None)
            while ctx is not None and ctx.parent is not None:  # the subcommand names, whatever started madrep
                names.append(ctx.info_name)
                ctx = ctx.parent
            cmd = " ".join(reversed(names))
            hint = f" (see madrep {cmd} --help)".replace("  ", " ") if cmd else " (see madrep --help)"
            print(f"madrep: error: {msg}{hint}", file=sys.stderr)
            return 2
        if isinstance(e, Abort):
            return 130
        raise
    finally:
        _leave_process_group()
    return 0


def _leave_process_group() -> None:
    """Under torchrun, leave the trainers' process group once the command is done (torch is only
    looked at when something imported it)."""
    torch = sys.modules.get("torch")
    dist = getattr(torch, "distributed", None) if torch is not None else None
    if dist is not None and dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


if __name__ == "__main__":
    sys.exit(main())
