"""``eval agents``: learning curves of agent runs aggregated over seeds (thesis Figs 6.5, 6.6, 7.4, 7.5).

Per seed the curve is the running mean of the episode return over ``window`` episodes (100 in
the thesis), plotted against env steps; seeds are shown as mean ± std. Per agent the report gives:

* ``steps_to_threshold``: mean over seeds of the first env step at which the running mean reaches
  ``threshold`` × the largest return any episode of the compared runs got (a seed that never
  reaches it counts as its full budget); ``n_seeds_reached`` counts the seeds that did (none when no
  episode got a positive return: the threshold is then undefined);
* ``n_seeds_succeeded`` / ``first_success_per_seed`` / ``successes_per_seed``: the seeds in which at least
  one episode's return reached that level, the env step at which the first did, and how many did (a
  sparse task solved now and then, as Montezuma's key in Fig. 5.5, never lifts a running mean);
* ``final_mean_return``: mean over seeds of the mean return of the last ``window`` episodes;
* ``mean_path_length``: mean length of the successful episodes among those last episodes;
* ``greedy_path_length`` / ``n_greedy_solved``: the final greedy policy's path where it solves the task;
* ``shortest_path_length``: exact MAD from start to goal, where the world has one;
* ``region_option_success`` / ``_per_seed`` (invariant-hrl): the share of region-option runs o_{z,z'} that ended in
  their target region z' (§5.3.3: controllability should help "learning successful and safe transitions between
  regions"), from the per-option ``outcomes`` of ``option_graph.json``; None for other agents.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from madrep.config import check_config, option
from madrep.errors import BadInput
from madrep.tables import format_table

if TYPE_CHECKING:
    from madrep.load import AgentRun


@dataclass
class AgentEvalConfig:
    threshold: float = option(0.9, "Fraction of the largest episode return the running mean must reach (steps_to_threshold).",
                              flag="--return-threshold", old=("--threshold",), minimum=0.0)
    window: int = option(100, "Running-mean window in episodes (the thesis: 100).", minimum=1)


def running_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` values at every index (fewer at the start)."""
    c = np.concatenate([[0.0], np.cumsum(np.asarray(x, dtype=np.float64))])
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(0, i - window)
    return (c[i] - c[lo]) / (i - lo)


def steps_to_threshold(run: AgentRun, level: float, window: int) -> int | None:
    """First env step whose running mean over a full window (or the whole run, if shorter) reaches ``level``."""
    r = run.curve["return"]
    if len(r) == 0 or level <= 0:  # no episode of the compared runs got a positive return: nothing was reached
        return None
    rm = running_mean(r, window)
    full = np.arange(1, len(r) + 1) >= min(window, len(r))
    hit = np.flatnonzero(full & (rm >= level - 1e-12))
    return int(run.curve["step"][hit[0]]) if len(hit) else None


def first_success(run: AgentRun, level: float) -> tuple[int | None, int]:
    """(env step at the end of the first episode whose return reaches ``level``, number of such episodes); (None, 0)
    when none did or no episode of the compared runs got a positive return (``level`` 0)."""
    r = run.curve["return"]
    hit = np.flatnonzero(r >= level - 1e-12) if level > 0 else np.zeros(0, dtype=np.int64)
    return (int(run.curve["step"][hit[0]]) if len(hit) else None), int(len(hit))


def region_option_success(graph: dict[str, Any]) -> float | None:
    """Successes / runs over the region options of an invariant-hrl option graph; None without recorded outcomes."""
    ends = [o["outcomes"] for o in graph.get("options", ()) if o.get("kind") == "region" and "outcomes" in o]
    runs = sum(sum(e.values()) for e in ends)
    return round(sum(e.get("success", 0) for e in ends) / runs, 4) if runs else None


def _agent_report(runs: list[AgentRun], level: float, window: int) -> dict[str, Any]:
    hits = [steps_to_threshold(r, level, window) for r in runs]
    firsts = [first_success(r, level) for r in runs]
    finals, paths, greedy = [], [], []
    for r in runs:
        ret, length = r.curve["return"][-window:], r.curve["length"][-window:]
        finals.append(float(ret.mean()) if len(ret) else 0.0)
        ok = ret >= level - 1e-12
        if ok.any() and level > 0:
            paths.append(float(length[ok].mean()))
        if r.summary.get("greedy_length") is not None and r.summary.get("greedy_return", 0) >= level - 1e-12 and level > 0:
            greedy.append(float(r.summary["greedy_length"]))
    shortest = runs[0].summary.get("shortest_path_length")
    wall = [float(r.summary.get("wall_s", 0.0)) for r in runs]
    region = [region_option_success(r.option_graph) for r in runs]
    known = [v for v in region if v is not None]
    return {
        "agent": runs[0].agent, "env_id": runs[0].env_id,
        "steps_to_threshold": float(np.mean([h if h is not None else r.steps for h, r in zip(hits, runs)])),
        "steps_to_threshold_per_seed": [h for h in hits],
        "final_mean_return": round(float(np.mean(finals)), 4), "final_std_return": round(float(np.std(finals)), 4),
        "mean_path_length": round(float(np.mean(paths)), 2) if paths else None,
        "greedy_path_length": round(float(np.mean(greedy)), 2) if greedy else None, "n_greedy_solved": len(greedy),
        "shortest_path_length": shortest, "n_seeds": len(runs), "n_seeds_reached": sum(h is not None for h in hits),
        "n_seeds_succeeded": sum(f is not None for f, _ in firsts), "first_success_per_seed": [f for f, _ in firsts],
        "successes_per_seed": [n for _, n in firsts],
        "region_option_success": round(float(np.mean(known)), 4) if known else None, "region_option_success_per_seed": region,
        "steps": runs[0].steps, "threshold_return": round(level, 6), "wall_s_mean": round(float(np.mean(wall)), 1),
        "env_steps_per_s": round(float(np.mean([r.summary.get("env_steps_per_s", 0.0) for r in runs])), 1),
    }


def evaluate_agents(run_dirs: Sequence[str], config: AgentEvalConfig | None = None, *, plot_dir: str | None = None) -> dict[str, Any]:
    """Aggregate agent runs by agent (and env, when several envs are given); flat for one group."""
    cfg = config or AgentEvalConfig()
    check_config(cfg)
    if not run_dirs:
        raise BadInput("eval agents: give at least one train-agent run")
    from madrep.load import load_agent_run  # torch: only when the command runs

    runs = [load_agent_run(d) for d in run_dirs]
    envs = sorted({r.env_id for r in runs})
    groups: dict[str, list[AgentRun]] = {}
    for r in runs:
        groups.setdefault(r.agent if len(envs) == 1 else f"{r.agent}@{r.env_id}", []).append(r)
    best = max(float(r.curve["return"].max()) if len(r.curve["return"]) else 0.0 for r in runs)
    level = cfg.threshold * best
    reports = {name: _agent_report(rs, level, cfg.window) for name, rs in groups.items()}
    if plot_dir is not None:
        learning_curves(groups, cfg.window, Path(plot_dir) / "curves.png", level)
    return next(iter(reports.values())) if len(reports) == 1 else reports


def learning_curves(groups: dict[str, list[AgentRun]], window: int, dest: Path, level: float) -> Path:
    """Running-mean return against env steps, mean ± std over seeds, one line per agent."""
    from madrep.eval.plots import pyplot, save_png

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name, rs in groups.items():
        grid = np.linspace(0, max(r.steps for r in rs), 200)
        ys = []
        for r in rs:
            rm = running_mean(r.curve["return"], window) if len(r.curve["return"]) else np.zeros(1)
            st = r.curve["step"] if len(r.curve["step"]) else np.zeros(1)
            ys.append(np.interp(grid, st, rm, left=0.0))
        ys = np.array(ys)
        m, s = ys.mean(0), ys.std(0)
        ax.plot(grid, m, label=f"{name} ({len(rs)} seeds)")
        ax.fill_between(grid, m - s, m + s, alpha=0.2)
    ax.axhline(level, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"return (running mean, {window} episodes)")
    ax.legend(fontsize=8)
    return save_png(fig, dest)


def format_agents(report: dict[str, Any]) -> str:
    """One row per agent."""
    reps = [report] if "agent" in report else list(report.values())
    keys = ["agent", "env_id", "n_seeds", "n_seeds_reached", "n_seeds_succeeded", "steps_to_threshold", "final_mean_return", "mean_path_length",
            "greedy_path_length", "shortest_path_length", "env_steps_per_s"]
    if any(r.get("region_option_success") is not None for r in reps):  # invariant-hrl runs
        keys.insert(-1, "region_option_success")
    return format_table([[r.get(k) for k in keys] for r in reps], header=keys)
