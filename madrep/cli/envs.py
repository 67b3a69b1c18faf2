"""``madrep envs``: list the registered environments, or describe one."""
from __future__ import annotations

from typing import Optional

import typer

from madrep.cli import app
from madrep.cli._options import NoProgress


@app.command("envs")
def envs(
    env_id: Optional[str] = typer.Argument(None, help="Describe this env (spaces, horizon, start, goal, number of states). Default: list all envs."),
    discrete: bool = typer.Option(False, "--discrete", help="List only the grid worlds with an exact state graph (exact MAD). Default: all envs."),
    quiet: NoProgress = False,
) -> None:
    """List every madrep environment id (gymnasium namespace madrep/) with a one-line description."""
    from madrep.envs import describe_env, is_discrete_world, list_envs, provides_state
    from madrep.tables import format_table

    if env_id is not None:
        typer.echo(format_table(describe_env(env_id), ("field", "value"), align="ll", rule=False))
        return
    rows = [(eid, "grid" if is_discrete_world(eid) else "atari" if provides_state(eid) else "goal", desc) for eid, desc in list_envs()]
    if discrete:
        rows = [r for r in rows if r[1] == "grid"]
    typer.echo(format_table(rows, ("id", "kind", "description"), align="lll", rule=False))
