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
    (["--hidden", "16"], ["--hidden", "16,16"], "--hidden 16 is deprecated, use --hidden 16,16 (one layer: --hidden 16,)"),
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
    with pytest.raises(BadInput, match="--input-bins: expected auto | none or an int, got 'many'"):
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


# --------------------------------------------------------------------------- every command against the table
def _commands():
    from madrep.cli import leaf_commands

    return leaf_commands()


def _options(cmd, hidden):
    return {o for p in cmd.params if p.param_type_name == "option" and p.hidden == hidden for o in (*p.opts, *p.secondary_opts)}


def test_every_visible_option_is_in_the_vocabulary_and_none_is_a_second_spelling():
    from madrep.cli.vocabulary import DEPRECATED, DISTINCT, VOCABULARY, flags

    commands = _commands()
    assert len(commands) >= 19
    known = flags()
    assert len(known) == len(VOCABULARY), "a flag is listed twice"
    assert len({idea for idea, _, _ in VOCABULARY}) == len(VOCABULARY), "an idea is listed twice"
    short = {"-q", "-k", "-h"}  # --quiet, --regions, --help
    old = {spelling.split()[0] for spelling, _, _ in DEPRECATED}
    visible_everywhere = set()
    for name, cmd in commands.items():
        visible = {o for o in _options(cmd, hidden=False) if not o.startswith("--no-")} - short
        visible_everywhere |= visible
        assert visible - known == set(), f"{name}: options missing from madrep/cli/vocabulary.py"
        assert visible & (old - known) == set(), f"{name}: shows a deprecated spelling"
    for second in ("--batch", "--bins", "--threshold", "--layers", "--episode-steps"):
        assert second not in visible_everywhere
    # look-alikes (--batch / --batch-size, --seed / --seeds) name one idea twice unless declared distinct
    def stem(flag):
        return flag.removeprefix("--").removesuffix("-size").removesuffix("s")
    by_stem: dict = {}
    for flag in sorted(visible_everywhere):
        by_stem.setdefault(stem(flag), []).append(flag)
    alike = [tuple(v) for v in by_stem.values() if len(v) > 1]
    alike += [(a, b) for a in visible_everywhere for b in visible_everywhere if a < b and b.startswith("--eval-") and a == "--" + b[7:]]
    assert sorted(alike) == sorted(DISTINCT)


def _dummy_args(cmd, tmp_path):
    """Values for the command's required arguments and options (never used: the command body does not run)."""
    args = []
    for p in cmd.params:
        if p.required:
            value = "3" if p.bare_type() in ("int", "float") else str(tmp_path / "x")
            args += [value] if p.param_type_name == "argument" else [p.opts[0], value]
    return args


def _resolved(argv, monkeypatch, capsys):
    """The values a command's own function receives for ``argv`` (not run), and the stderr lines."""
    import madrep.cli._options as options
    from madrep.cli import main

    seen = []

    def invoke(fn, **kwargs):
        if getattr(fn, "_madrep_wrapper", False):
            return fn(**kwargs)
        seen.append({k: v for k, v in kwargs.items() if not hasattr(v, "get_parameter_source")})  # a click context (train-agent): new per call

    monkeypatch.setattr(options, "_invoke", invoke)
    rc = main(argv)
    err = [line for line in capsys.readouterr().err.splitlines() if line]
    assert rc == 0 and len(seen) == 1, (argv, rc, err)
    return seen[0], err


def test_every_deprecated_spelling_works_warns_once_and_equals_the_new(tmp_path, monkeypatch, capsys):
    import shlex

    from madrep.cli.vocabulary import DEPRECATED

    commands = _commands()
    covered = {name: set() for name in commands}
    for old, spelled, where in DEPRECATED:
        for name in where:
            new = spelled
            cmd = commands[name]
            if "{w}" in new:  # the command's own default width
                new = new.replace("{w}", next(p.default for p in cmd.params if "--hidden" in p.opts).split(",")[0])
            base = [*name.split(), *_dummy_args(cmd, tmp_path)]
            got, err = _resolved([*base, *shlex.split(old)], monkeypatch, capsys)
            want, err_new = _resolved([*base, *shlex.split(new)], monkeypatch, capsys)
            assert got == want, (name, old, new)
            assert err_new == [] and len(err) == 1, (name, old, err)
            assert err[0].startswith(f"madrep: warning: {old.split()[0]}") and f" is deprecated, use {new.split()[0]}" in err[0], err
            covered[name] |= {t for t in shlex.split(old) if t.startswith("-") and not t[1:2].isdigit()}
    for name, cmd in commands.items():  # every hidden option is a deprecated spelling listed in the table
        assert _options(cmd, hidden=True) <= covered[name] | {"--no-" + o[2:] for o in covered[name]}, name
        assert {o for o in _options(cmd, hidden=True)} >= {o for o in covered[name] if o not in _options(cmd, hidden=False)}, name


def test_old_run_directories_load_and_embed_identically(tmp_path):
    """Runs recorded with an int ``hidden`` and ``layers`` (before --hidden took widths) load into the same networks."""
    import json

    import numpy as np
    import torch

    import madrep
    import madrep.envs as envs
    from madrep.envs.grid_walks import grid_random_walks
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.dynamics import train_dynamics
    from madrep.train.compression import train_compression
    from madrep.train.configs import CompressionConfig, DynamicsConfig

    torch.set_num_threads(1)
    ds = grid_random_walks(envs.make("NineRooms0-v0", random_start=True, goal=None, max_steps=30).unwrapped, 20, seed=1)
    train_embedding(ds, tmp_path / "emb", EmbeddingConfig(steps=5, eval_every=5, dim=8, hidden=(16, 16, 16)), progress=False)
    train_dynamics(ds, tmp_path / "dyn", DynamicsConfig(embedding=str(tmp_path / "emb"), steps=5, hidden=(8, 8), log_every=5), progress=False)
    train_compression(ds, tmp_path / "comp", CompressionConfig(n_regions=3, steps=5, hidden=(16, 16), restarts=1), progress=False)
    obs, act = ds.observations[:50], torch.as_tensor(ds.actions[:50])

    def outputs():
        emb, dyn, comp = (madrep.load_embedding(tmp_path / "emb"), madrep.load_dynamics(tmp_path / "dyn"),
                          madrep.load_compression(tmp_path / "comp"))
        z = emb.embed(obs)
        return np.asarray(z), dyn.predict(torch.as_tensor(np.asarray(z)), act).numpy(), comp.probs(obs)

    new = outputs()
    for run, width, depth in (("emb", 16, 3), ("dyn", 8, 2), ("comp", 16, 2)):  # rewrite as an old run recorded it
        path = tmp_path / run / "config.json"
        cfg = json.loads(path.read_text())
        assert cfg["arch"]["hidden"] == [width] * depth and "layers" not in cfg["arch"]
        cfg["arch"].update(hidden=width, layers=depth)
        cfg["config"].update(hidden=width, layers=depth)
        path.write_text(json.dumps(cfg))
    for a, b in zip(new, outputs()):
        assert a.shape[0] == 50 and np.array_equal(a, b)


def test_an_old_recorded_config_reads_as_widths():
    import warnings

    from madrep.config import from_dict
    from madrep.train.configs import CompressionConfig, DynamicsConfig, EmbeddingConfig

    assert from_dict(EmbeddingConfig, {"hidden": 32, "layers": 3, "batch": 64}).hidden == (32, 32, 32)
    assert from_dict(DynamicsConfig, {"hidden": [8, 4]}).hidden == (8, 4)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert CompressionConfig(hidden=16).hidden == (16, 16)  # the Python API's old form, for a release
    assert [str(w.message) for w in caught] == ["hidden=16 is deprecated, use hidden=(16, 16)"]
