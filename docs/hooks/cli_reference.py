"""mkdocs hook: the CLI reference page (and the environment table), generated from the code at build time.

``docs/reference/cli.md`` holds an introduction and the marker ``<!-- cli-reference -->``; this
hook replaces the marker with every command and subcommand of ``madrep`` (walked with
``typer.main.get_command``), its usage line, help text, arguments and every visible option with
its type, default and help. Hidden options (deprecated spellings) are left out, as in ``--help``.
Nothing on the page is written by hand, so it follows the options as they change.

It also shows the docstrings' Sphinx roles (``:class:`X```) on the API page as code.
``render()`` is importable on its own (``tests/test_site.py`` checks its output without mkdocs).
"""
from __future__ import annotations

import html
import re
import sys
from pathlib import Path
from typing import Any, Iterator

MARKER = "<!-- cli-reference -->"
PAGE = "reference/cli.md"
ENV_MARKER = "<!-- env-list -->"  # docs/environments.md: the table of `madrep envs`, from madrep.envs.list_envs()
ENV_PAGE = "environments.md"
ROOT = Path(__file__).resolve().parents[2]  # the checkout whose madrep is documented


def _app():
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import typer.main

    from madrep.cli import _register, app

    _register()
    return typer.main.get_command(app)


def commands() -> list[tuple[tuple[str, ...], Any]]:
    """(path, command) of the root and every command and subcommand, depth first, names sorted."""
    _app()
    from madrep.cli import command_tree

    return command_tree()


def visible_params(cmd: Any) -> list[Any]:
    """The command's arguments and options as ``--help`` shows them (hidden ones left out)."""
    return [p for p in cmd.params if not getattr(p, "hidden", False)]


def anchor(path: tuple[str, ...]) -> str:
    return "-".join(("madrep", *path))


def _cell(text: Any) -> str:
    """Plain text made safe for one Markdown table cell (no HTML, no emphasis, no column breaks)."""
    s = " ".join(str(text).split())
    s = html.escape(s, quote=False).replace("\\", "\\\\")
    for ch in "|*_`[]":
        s = s.replace(ch, "\\" + ch)
    return s


def _code(text: str) -> str:
    text = str(text).replace("|", "\\|")
    tick = "``" if "`" in text else "`"
    return f"{tick} {text} {tick}" if text.startswith("`") or text.endswith("`") else f"{tick}{text}{tick}"


def _type(p: Any) -> str:
    """The value's type: from typer's type descriptor (vendored click) or click's ParamType."""
    if getattr(p, "is_flag", False) and not getattr(p, "secondary_opts", None):
        return "flag"
    desc = getattr(p, "type_descriptor", None)
    if desc is not None:
        if getattr(desc, "is_choice", False) and desc.choices is not None:
            out = " \\| ".join(str(getattr(c, "value", c)) for c in desc.choices)
        else:
            ann = getattr(desc, "annotation", None)
            out = getattr(ann, "__name__", None) or str(ann).replace("typing.", "")
    else:
        t = getattr(p, "type", None)
        choices = getattr(t, "choices", None)
        names = {"integer": "int", "text": "str", "boolean": "bool"}
        out = " \\| ".join(map(str, choices)) if choices else names.get(getattr(t, "name", ""), getattr(t, "name", "str"))
    if getattr(p, "multiple", False) or getattr(p, "nargs", 1) == -1:
        out += ", repeatable" if p.param_type_name == "option" else ", several"
    return _cell(out) if "\\|" not in out else out


def _default(p: Any) -> str:
    d = getattr(p, "default", None)
    if getattr(p, "required", False):
        return "required"
    if callable(d) or d is None or (isinstance(d, (list, tuple)) and not d):
        return "–"
    if isinstance(d, bool):
        if getattr(p, "secondary_opts", None):
            return _code(p.opts[0] if d else p.secondary_opts[0])
        return "on" if d else "off"
    return _code(repr(d) if d == "" else str(d))


def _names(p: Any) -> str:
    if p.param_type_name == "argument":
        return _code((p.metavar or p.name).upper())
    opts = sorted(p.opts, key=lambda o: (not o.startswith("--"), o))
    out = ", ".join(_code(o) for o in opts)
    if getattr(p, "secondary_opts", None):
        out += " / " + ", ".join(_code(o) for o in p.secondary_opts)
    return out


def _help_text(text: str) -> list[str]:
    """A command's docstring as Markdown: paragraphs kept, example lines set as code."""
    out: list[str] = []
    for para in str(text or "").replace("\b", "").strip().split("\n\n"):
        para = para.strip()
        if not para:
            continue
        head, sep, rest = para.partition(":")
        if sep and head.strip().startswith("Example") and "madrep" in rest:
            out += [f"*{_cell(head.strip())}:*", "", "```bash", *(" ".join(line.split()) for line in rest.strip().splitlines()), "```", ""]
        else:
            out += [_cell(para), ""]
    return out


def _usage(path: tuple[str, ...], cmd: Any, ctx: Any) -> str:
    pieces = cmd.collect_usage_pieces(ctx)
    return " ".join(["madrep", *path, *pieces])


def _table(params: list[Any]) -> list[str]:
    rows = ["| name | type | default | help |", "|---|---|---|---|"]
    for p in params:
        rows.append(f"| {_names(p)} | {_type(p)} | {_default(p)} | {_cell(getattr(p, 'help', None) or '')} |")
    return rows + [""]


def render() -> str:
    """The Markdown of every command: headings ``madrep CMD [SUB]`` with stable anchors."""
    all_cmds = commands()
    out = ["## Commands", "", "| command | what it does |", "|---|---|"]
    for path, cmd in all_cmds[1:]:
        short = (cmd.help or "").strip().split("\n\n")[0]
        out.append(f"| [{_code(' '.join(('madrep', *path)))}](#{anchor(path)}) | {_cell(short)} |")
    out.append("")
    ctxs: dict[tuple[str, ...], Any] = {}
    for path, cmd in all_cmds:
        parent = ctxs.get(path[:-1]) if path else None
        ctx = cmd.context_class(cmd, info_name=path[-1] if path else "madrep", parent=parent)
        ctxs[path] = ctx
        level = "#" * min(2 + len(path), 4)
        title = " ".join(("madrep", *path))
        out += [f"{level} {title} {{ #{anchor(path)} }}", ""]
        out += ["```text", _usage(path, cmd, ctx) if path else "madrep [OPTIONS] COMMAND [ARGS]...", "```", ""]
        out += _help_text(cmd.help or "")
        subs = {n: c for n, c in (getattr(cmd, "commands", None) or {}).items() if not getattr(c, "hidden", False)}
        if subs:
            out += ["Subcommands: " + ", ".join(f"[{_code(n)}](#{anchor((*path, n))})" for n in sorted(subs)) + ".", ""]
        params = visible_params(cmd)
        args = [p for p in params if p.param_type_name == "argument"]
        opts = [p for p in params if p.param_type_name != "argument"]
        if args:
            out += ["**Arguments**", ""] + _table(args)
        panels: dict[str, list[Any]] = {}
        for p in opts:
            panels.setdefault(getattr(p, "rich_help_panel", None) or "Options", []).append(p)
        for panel, ps in panels.items():
            out += [f"**{_cell(panel)}**", ""] + _table(ps)
        if path:
            out += [f"`{title} --help` (`-h`) prints the same on the terminal.", ""]
    return "\n".join(out)


def render_envs() -> str:
    """The table that ``madrep envs`` prints: every registered madrep env id with its kind and description."""
    _app()
    from madrep.envs import is_discrete_world, list_envs, provides_state

    rows = ["| id | kind | description |", "|---|---|---|"]
    for env_id, desc in list_envs():  # the kinds as `madrep envs` names them
        kind = "grid" if is_discrete_world(env_id) else "atari" if provides_state(env_id) else "goal"
        rows.append(f"| {_code(env_id)} | {kind} | {_cell(desc)} |")
    return "\n".join(rows)


_ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc):<code>(~?)([^<]+)</code>")


def sphinx_roles_as_code(page_html: str) -> str:
    """Docstrings cite names in Sphinx style (:class:`~madrep.errors.RunDirError`); show them as code
    (``~`` keeps the last component, as Sphinx does)."""
    return _ROLE.sub(lambda m: f"<code>{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}</code>", page_html)


def on_page_content(html_text: str, page: Any, config: Any, files: Any, **kwargs: Any) -> str:
    return sphinx_roles_as_code(html_text) if page.file.src_uri == "reference/api.md" else html_text


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any, **kwargs: Any) -> str:
    for name, marker, fill in ((PAGE, MARKER, render), (ENV_PAGE, ENV_MARKER, render_envs)):
        if page.file.src_uri == name:
            if marker not in markdown:
                raise ValueError(f"docs/{name}: the marker {marker} is missing")
            return markdown.replace(marker, fill())
    return markdown
