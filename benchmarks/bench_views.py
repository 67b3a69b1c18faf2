"""The same point-maze trajectories seen through views (madrep.envs.views): learned MAD per view, wall time, peak RSS.

For each view: ``madrep collect`` (same seed, so the same trajectories as the (x, y) view), ``madrep
train-embedding`` with every default (``--objective auto``), ``madrep eval mad`` at the view of every
free-cell centre. Each command runs in its own process; its wall time and peak resident memory
(``wait4``) go into the report beside the metrics, one JSON per view::

    python benchmarks/bench_views.py --maze medium --views xy,lift-29,lift-64,distract-6,pixels-64 \\
        --work runs/views --reports docs/results/reports/views
    python benchmarks/bench_views.py --maze medium --views lift-29 --episodes 5000 --tag 1m   # 1M transitions
    python benchmarks/bench_views.py --maze medium --views pixels-64 --episodes 1000 --tag 200k --clean \
        --train-args '--encoder cnn-s4 --steps 200'        # 200k frames of 64x64x3 (2.3 GB, memory-mapped)

Prints one line per view: objective, Pearson / ratio CV, train wall seconds and peak RSS, split into anonymous memory
(the process's own arrays) and file-backed pages (the memory-mapped dataset, which the kernel reclaims under pressure).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ENVS = {"medium": "PointMaze_Medium-v3", "large": "PointMaze_Large-v3", "umaze": "PointMaze_UMaze-v3"}


def _rss_kb(pid: int) -> tuple[int, int]:
    """(RssAnon, RssFile) of a live process in kB, from /proc (0, 0 once it has gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0, 0
    val = {ln.split(":")[0]: int(ln.split()[1]) for ln in text.splitlines() if ln.startswith(("RssAnon", "RssFile"))}
    return val.get("RssAnon", 0), val.get("RssFile", 0)


def run(argv: list[str], poll_s: float = 0.25) -> tuple[float, float, float, float]:
    """Run ``madrep ARGV`` in a child process: (wall seconds, peak RSS in MB (``wait4``), peak anonymous RSS and peak
    file-backed RSS in MB (polled from /proc every ``poll_s``): memory-mapped frames count as file-backed pages, which
    the kernel drops under pressure, the process's own arrays as anonymous); raise on failure."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "madrep", *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    anon = file = 0
    while True:
        done, status, usage = os.wait4(p.pid, os.WNOHANG)  # reaps the child once, with its rusage
        if done:
            break
        a, f = _rss_kb(p.pid)
        anon, file = max(anon, a), max(file, f)
        time.sleep(poll_s)
    wall = time.perf_counter() - t0
    err = p.stderr.read().decode() if p.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"madrep {' '.join(argv)} failed:\n{err}")
    return wall, usage.ru_maxrss / 1024.0, anon / 1024.0, file / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maze", default="medium", choices=sorted(ENVS))
    ap.add_argument("--views", default="xy,lift-29,lift-64,distract-6", help="comma-separated view names")
    ap.add_argument("--episodes", type=int, default=1000, help="navigate episodes of 200 steps")
    ap.add_argument("--work", default="runs/views", help="datasets and run directories")
    ap.add_argument("--reports", default=None, help="write REPORTS/MAZE-VIEW[-TAG].json")
    ap.add_argument("--tag", default="", help="suffix of the run and report names (e.g. 1m); the dataset is named by its "
                    "maze, view, --episodes and --seed, so tags that change only --train-args share it")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train-args", default="", help="extra train-embedding options, e.g. '--steps 6000'")
    ap.add_argument("--clean", action="store_true", help="delete each view's run directory after its line, and its dataset "
                    "where this run collected it")
    a = ap.parse_args()
    env = ENVS[a.maze]
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    sized = (a.episodes, a.seed) != (ap.get_default("episodes"), ap.get_default("seed"))  # datasets other than the default one
    for view in a.views.split(","):
        name = f"{a.maze}-{view}" + (f"-{a.tag}" if a.tag else "")
        data = work / (f"{a.maze}-{view}" + (f"-{a.episodes}ep-seed{a.seed}" if sized else "") + ".hdf5")
        out, report = work / f"{name}-emb", work / f"{name}.json"
        kwargs = json.dumps({"view": view})
        collected = not data.exists()
        if collected:
            run(["collect", "--env", env, "--policy", "navigate", "--episodes", str(a.episodes), "--max-steps", "200",
                 "--seed", str(a.seed), "--env-kwargs", kwargs, "--format", "hdf5", "--out", str(data), "--quiet"])
        wall, rss, anon, mapped = run(["train-embedding", str(data), "--out", str(out), "--overwrite", "--seed", str(a.seed), "--quiet",
                         *a.train_args.split()])
        run(["eval", "mad", str(out), "--env", env, "--env-kwargs", kwargs, "--report", str(report)])
        metrics = json.loads(report.read_text())
        summary = json.loads((out / "summary.json").read_text())
        metrics.update({"view": view, "maze": a.maze, "transitions": a.episodes * 200, "train_wall_s": round(wall, 1),
                        "train_peak_rss_mb": round(rss, 0), "train_peak_anon_mb": round(anon, 0), "train_peak_file_mb": round(mapped, 0),
                        "data_file_mb": round(data.stat().st_size / 2**20, 0), "train_args": a.train_args, "train_time_s": round(float(summary["train_time_s"]), 1),
                        "setup_s": round(float(summary["setup_s"]), 1), "steps": int(summary["steps"]),
                        "graph": summary.get("stitch_graph")})
        for k in ("run_dir", "holdout"):
            metrics.pop(k, None)
        if a.reports:
            Path(a.reports).mkdir(parents=True, exist_ok=True)
            (Path(a.reports) / f"{name}.json").write_text(json.dumps(metrics, indent=1) + "\n")
        print(f"{name:28s} {metrics['objective']:14s} pearson {metrics['pearson']:.4f} ratio_cv {metrics['ratio_cv']:.4f} "
              f"train {wall:6.1f} s (setup {metrics['setup_s']:.1f} s) peak RSS {rss:6.0f} MB (anonymous {anon:.0f}, file-backed "
              f"{mapped:.0f}; data file {data.stat().st_size / 2**20:.0f} MB)", flush=True)
        if a.clean:
            if collected:
                data.unlink()
            shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
