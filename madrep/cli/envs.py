"""``madrep envs``: list the registered environments, or describe one."""
from __future__ import annotations

from typing import Optional

import typer

from madrep.cli import app


def format_table(rows: list[tuple[str, ...]], header: tuple[str, ...]) -> str:
    """Rows as an aligned plain-text table (left-aligned columns, two spaces apart)."""
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    return "\n".join("  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip() for r in [header, *rows])


@app.command("envs")
def envs(
    env_id: Optional[str] = typer.Argument(None, help="Describe this env (spaces, horizon, start, goal, number of states). Default: list all envs."),
    discrete: bool = typer.Option(False, "--discrete", help="List only the grid worlds with an exact state graph (exact MAD). Default: all envs."),
) -> None:
    """List every madrep environment id (gymnasium namespace madrep/) with a one-line description."""
    from madrep.envs import describe_env, is_discrete_world, list_envs

    if env_id is not None:
        typer.echo(format_table(describe_env(env_id), ("field", "value")))
        return
    rows = [(eid, "grid" if is_discrete_world(eid) else "goal", desc) for eid, desc in list_envs()]
    if discrete:
        rows = [r for r in rows if r[1] == "grid"]
    typer.echo(format_table(rows, ("id", "kind", "description")))
