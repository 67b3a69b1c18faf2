"""One CLI vocabulary: deprecated spellings (madrep.config.option's old / words / old_depth and
madrep.cli._options.deprecated_flags) work as the new flag and print one warning line each."""
from dataclasses import dataclass
from typing import Annotated

import pytest
import typer

from madrep.cli._options import config_options, deprecated_flags
from madrep.config import check_config, option
from madrep.errors import BadInput


@dataclass
class _Toy:
    batch_size: int = option(32, "Batch.", old=("--batch",), minimum=1)
    lr: float = option(0.0, "Learning rate (auto: the objective's own).", words={"auto": 0.0}, minimum=0.0)
    input_bins: int = option(-1, "Bins.", words={"auto": -1, "none": 0}, old=("--bins",), minimum=1)
    hidden: tuple[int, ...] = option((8, 8), "Widths.", old_depth="--layers", minimum=1)
    per: bool = option(True, "PER.", flag="--per/--no-per", old=("--prioritized/--no-prioritized",))


def _toy_app(seen: list):
    app = typer.Typer(add_completion=False)

    @app.command()
    @config_options(_Toy)
    def run(config: _Toy = None) -> None:
        check_config(config)
        seen.append(config)

    @app.command()
    @deprecated_flags(distance_threshold=("--threshold", "-t"))
    def part(distance_threshold: Annotated[float, typer.Option("--distance-threshold", help="d_t.")] = 4.0) -> None:
        seen.append(distance_threshold)

    return app


def _call(args, capsys):
    seen: list = []
    _toy_app(seen)(args=args, standalone_mode=False)
    return seen[-1], [line for line in capsys.readouterr().err.splitlines() if line]


@pytest.mark.parametrize("old, new, warning", [
    (["--batch", "7"], ["--batch-size", "7"], "--batch is deprecated, use --batch-size"),
    (["--lr", "0"], ["--lr", "auto"], "--lr 0 is deprecated, use --lr auto"),
    (["--bins", "-1"], ["--input-bins", "auto"], "--bins -1 is deprecated, use --input-bins auto"),
    (["--bins", "4"], ["--input-bins", "4"], "--bins is deprecated, use --input-bins"),
    (["--input-bins", "0"], ["--input-bins", "none"], "--input-bins 0 is deprecated, use --input-bins none"),
    (["--layers", "3"], ["--hidden", "8,8,8"], "--layers 3 is deprecated, use --hidden 8,8,8"),
    (["--hidden", "16", "--layers", "3"], ["--hidden", "16,16,16"], "--hidden 16 --layers 3 is deprecated, use --hidden 16,16,16"),
    (["--hidden", "16"], ["--hidden", "16,16"], "--hidden 16 is deprecated, use --hidden 16,16"),
    (["--no-prioritized"], ["--no-per"], "--prioritized is deprecated, use --per"),
])
def test_deprecated_spelling_acts_as_the_new_one_and_warns_once(old, new, warning, capsys):
    got, err = _call(["run", *old], capsys)
    want, err_new = _call(["run", *new], capsys)
    assert got == want and err_new == []
    assert err == [f"madrep: warning: {warning}"]


def test_words_and_defaults(capsys):
    cfg, err = _call(["run"], capsys)
    assert (cfg.batch_size, cfg.lr, cfg.input_bins, cfg.hidden, cfg.per) == (32, 0.0, -1, (8, 8), True) and err == []
    cfg, err = _call(["run", "--lr", "0.5", "--input-bins", "4", "--hidden", "5,", "--batch-size", "3"], capsys)
    assert (cfg.lr, cfg.input_bins, cfg.hidden, cfg.batch_size) == (0.5, 4, (5,), 3) and err == []
    with pytest.raises(BadInput, match="--input-bins: expected auto | none or a int, got 'many'"):
        _call(["run", "--input-bins", "many"], capsys)
    with pytest.raises(BadInput, match="--layers: repeats one width"):
        _call(["run", "--hidden", "4,5", "--layers", "2"], capsys)
    with pytest.raises(BadInput, match="--layers: must be at least 1"):
        _call(["run", "--layers", "0"], capsys)
    with pytest.raises(BadInput, match="--input-bins: must be at least 1, got -3"):
        _call(["run", "--input-bins", "-3"], capsys)


def test_deprecated_flags_of_plain_options(capsys):
    assert _call(["part", "-t", "2.5"], capsys) == (2.5, ["madrep: warning: -t is deprecated, use --distance-threshold"])
    assert _call(["part", "--threshold", "3"], capsys) == (3.0, ["madrep: warning: --threshold is deprecated, use --distance-threshold"])
    assert _call(["part", "--distance-threshold", "3"], capsys) == (3.0, [])
    assert _call(["part"], capsys) == (4.0, [])


def test_deprecated_spellings_are_hidden_from_help(capsys):
    import typer.main

    cmd = typer.main.get_command(_toy_app([])).commands["run"]
    visible = {o for p in cmd.params if not p.hidden for o in (*p.opts, *p.secondary_opts)}
    hidden = {o for p in cmd.params if p.hidden for o in (*p.opts, *p.secondary_opts)}
    assert {"--batch-size", "--lr", "--input-bins", "--hidden", "--per", "--no-per"} <= visible
    assert hidden == {"--batch", "--bins", "--layers", "--prioritized", "--no-prioritized"}
