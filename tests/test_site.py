"""The documentation site (mkdocs.yml, docs/): it builds with --strict, its generated CLI reference holds
every command and option, its API reference every public loader, its pages tell no history, and every
`madrep ...` command its pages show uses options that exist."""
from __future__ import annotations

import html
import importlib.util
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
HISTORY = re.compile(r"UTC|load average|this round|earlier|/tmp/|@WALL@")


def _hook():
    spec = importlib.util.spec_from_file_location("cli_reference", DOCS / "hooks" / "cli_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _commands():
    """{('eval', 'mad'): click command, ...} of every command and group, walked from the typer app."""
    from madrep.cli import command_tree

    return dict(command_tree())


def _visible_opts(cmd) -> set[str]:
    opts = set()
    for p in cmd.params:
        if p.param_type_name == "option" and not p.hidden:
            opts.update(p.opts)
            opts.update(p.secondary_opts)
    return opts


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The site built by `mkdocs build --strict` (skipped where the docs extra is not installed)."""
    pytest.importorskip("mkdocs.commands.build", reason="mkdocs is not installed (pip install -e '.[docs]')")
    pytest.importorskip("mkdocstrings", reason="mkdocstrings is not installed (pip install -e '.[docs]')")
    pytest.importorskip("material", reason="mkdocs-material is not installed (pip install -e '.[docs]')")
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600, env=_env())
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


def _env():
    import os

    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _sections(page: str, ids: list[str]) -> dict[str, str]:
    """The HTML of each command's section: from its heading id to the next command heading."""
    starts = {}
    for anchor in ids:
        m = re.search(rf'<h\d id="{re.escape(anchor)}"', page)
        assert m, f"no heading with id {anchor}"
        starts[anchor] = m.start()
    order = sorted(starts, key=starts.get)
    return {a: page[starts[a] : starts[order[i + 1]] if i + 1 < len(order) else len(page)] for i, a in enumerate(order)}


def test_site_builds_with_every_command_option_and_loader(site):
    cli = html.unescape((site / "reference" / "cli" / "index.html").read_text())
    commands = _commands()
    ids = ["-".join(("madrep", *path)) for path in commands]
    sections = _sections(cli, ids)
    missing = [f"{' '.join(path)} {opt}" for path, cmd in commands.items() for opt in sorted(_visible_opts(cmd))
               if f"<code>{opt}</code>" not in sections["-".join(("madrep", *path))]]
    assert missing == []
    assert len(commands) >= 20 and sum(len(_visible_opts(c)) for c in commands.values()) >= 300

    api = (site / "reference" / "api" / "index.html").read_text()
    import madrep
    import madrep.load

    names = [n for n in madrep.__all__ if n != "__version__"] + _load_public()
    assert [n for n in names if f'id="madrep.load.{n}"' not in api] == []
    assert "__version__" in api
    envs = (site / "environments" / "index.html").read_text()
    from madrep.envs import list_envs

    assert [e for e, _ in list_envs() if f"<code>{e}</code>" not in envs] == []
    assert (site / "index.html").is_file() and (site / "equations" / "index.html").is_file()


def _load_public() -> list[str]:
    """madrep.load's public functions and classes (those it defines, not those it imports)."""
    import inspect

    import madrep.load

    return [n for n, obj in vars(madrep.load).items() if not n.startswith("_") and (inspect.isfunction(obj) or inspect.isclass(obj))
            and obj.__module__ == "madrep.load"]


def test_generated_cli_reference_has_every_command_and_visible_option():
    """The hook's Markdown (no mkdocs needed): each command's section lists its own visible options, no hidden one."""
    text = _hook().render()
    commands = _commands()
    heads = {m.group(1): m.start() for m in re.finditer(r"^#+ madrep[\w -]* \{ #([\w-]+) \}$", text, re.M)}
    assert set(heads) == {"-".join(("madrep", *p)) for p in commands}
    order = sorted(heads, key=heads.get)
    for path, cmd in commands.items():
        a = "-".join(("madrep", *path))
        i = order.index(a)
        section = text[heads[a] : heads[order[i + 1]] if i + 1 < len(order) else len(text)]
        rows = re.findall(r"^\| (`-.*?) \|", section, re.M)
        listed = set(re.findall(r"`(--?[\w-]+)`", " ".join(rows)))
        assert listed == _visible_opts(cmd), path
        for p in cmd.params:
            if p.param_type_name == "argument":
                assert f"`{(p.metavar or p.name).upper()}`" in section, (path, p.name)
    # a row carries type, default and help, as the config dataclass declares them: train-embedding --dim
    from madrep.train import EmbeddingConfig

    field = EmbeddingConfig.__dataclass_fields__["dim"]
    section = text[heads["madrep-train-embedding"] : min(v for v in heads.values() if v > heads["madrep-train-embedding"])]
    row = next(r for r in section.splitlines() if r.startswith("| `--dim` |"))
    assert row.split(" | ")[1:3] == ["int", f"`{field.default}`"]
    assert field.metadata["help"][:20] in row


def test_api_page_names_every_loader():
    text = (DOCS / "reference" / "api.md").read_text()
    import madrep

    for name in [n for n in madrep.__all__ if n != "__version__"] + _load_public():
        assert re.search(rf"^\s+- {name}$", text, re.M), name
    assert "__version__" in text


def test_docs_tell_no_history():
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}" for p in sorted(DOCS.rglob("*")) if p.is_file() and p.suffix in (".md", ".py", ".yml")
            for i, line in enumerate(p.read_text().splitlines(), 1) if HISTORY.search(line)]
    hits += [f"mkdocs.yml:{i}" for i, line in enumerate((ROOT / "mkdocs.yml").read_text().splitlines(), 1) if HISTORY.search(line)]
    hits += [f"README.md:{i}" for i, line in enumerate((ROOT / "README.md").read_text().splitlines(), 1) if HISTORY.search(line)]
    hits += [f"generated CLI reference: {line.strip()}" for line in _hook().render().splitlines() if HISTORY.search(line)]  # every --help
    assert hits == []


def test_readme_is_a_front_door():
    """README.md fits on a screen or two: at most 150 lines, with the two set-up commands."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    assert "bash scripts/demo.sh" in text and "bash scripts/test.sh" in text


def _shown_commands():
    """(page, command line) of every `madrep ...` line in the docs' bash blocks, continuation lines joined."""
    for page in sorted(DOCS.rglob("*.md")):
        for block in re.findall(r"```bash\n(.*?)```", page.read_text(), re.S):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.strip()
                if "madrep " not in line or line.startswith("#"):
                    continue
                for part in re.split(r"&&|;", line):
                    part = part.strip()
                    if "-m madrep " in part:
                        part = "madrep " + part.split("-m madrep ", 1)[1]
                    if part.startswith("madrep "):
                        yield page.relative_to(DOCS), part


def test_documented_commands_use_existing_options():
    """Every option of every command a page shows is a visible option of that command: a renamed option
    fails here until the page uses the current spelling."""
    commands = _commands()
    shown = list(_shown_commands())
    assert len(shown) >= 50
    bad = []
    for page, line in shown:
        tokens = shlex.split(line, comments=True)[1:]
        path: tuple[str, ...] = ()
        while tokens and (*path, tokens[0]) in commands:
            path = (*path, tokens.pop(0))
        if not path or getattr(commands[path], "commands", None):
            bad.append(f"{page}: {line} (no command)")
            continue
        opts = _visible_opts(commands[path]) | {"-h", "--help"}
        bad += [f"{page}: {' '.join(path)} {t}" for t in tokens if t.startswith("-") and not t.startswith("---") and t.split("=")[0] not in opts]
    assert bad == []


def test_add_objective_howto_runs(tmp_path):
    """The how-to's code registers an objective that trains and records itself."""
    import json

    import numpy as np
    import torch

    from madrep.data import Dataset
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.objectives import OBJECTIVES

    torch.set_num_threads(1)
    blocks = re.findall(r"```python\n(.*?)```", (DOCS / "howto" / "add-objective.md").read_text(), re.S)
    try:
        exec(compile(blocks[0] + "\n" + blocks[1], "add-objective.md", "exec"), {})
        rng = np.random.default_rng(0)
        eps = [{"observations": rng.integers(0, 5, (21, 2)).astype(np.float32), "actions": rng.integers(0, 4, 20), "rewards": np.zeros(20),
                "terminations": np.zeros(20, bool), "truncations": np.r_[np.zeros(19, bool), True]} for _ in range(10)]
        train_embedding(Dataset.from_episodes(eps), tmp_path / "run", EmbeddingConfig(objective="td-huber", steps=20), progress=False)
        cfg = json.loads((tmp_path / "run" / "config.json").read_text())
        assert cfg["objective_resolved"] == "td-huber"
        assert cfg["arch"]["head"] == "maxmean"  # the objective's default_head
        rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
        assert rows[0].startswith("step,") and float(rows[-1].split(",")[2]) > 0
    finally:
        OBJECTIVES.pop("td-huber", None)
