"""Scale-out figures of issue 15: loading, collecting, DDP throughput and quality, 10M-transition training.

    python benchmarks/bench_scale.py load      [--workdir /tmp/scale]   # load_dataset vs h5py, time and peak RSS
    python benchmarks/bench_scale.py collect   [--workdir /tmp/scale]   # collect: stepping vs writing (both layouts)
    python benchmarks/bench_scale.py ddp       [--steps 3000]           # 1 vs 2 gloo processes: throughput, Pearson
    python benchmarks/bench_scale.py big       [--steps 300]            # 10M transitions: peak RSS, Pearson

Datasets are made once and kept in --workdir: the 1M-transition file of the issue (20 000 random
walks x 50 steps on GridWorld40), in madrep's old episode layout and in the flat layout, and a
10M-transition NineRooms0 dataset (100 000 random walks x 100 steps). Every timed figure runs in
its own process, whose peak RSS (ru_maxrss) is reported beside it.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
GW40 = "madrep/GridWorld40-v0"
NINE = ("madrep/NineRooms0-v0", {"random_start": True})
CLIFF = ("madrep/CliffWalking-v0", {})


def child(code: str, env: dict | None = None) -> dict:
    """Run ``code`` (which sets ``out``, a dict) in a fresh interpreter; return out + its peak RSS in MB."""
    prog = ("import json, resource, time\n" + code +
            "\nout['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024\nprint('@@' + json.dumps(out))\n")
    res = subprocess.run([PY, "-c", prog], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})})
    line = [x for x in res.stdout.splitlines() if x.startswith("@@")]
    if res.returncode or not line:
        raise SystemExit(f"child failed ({res.returncode}):\n{res.stderr[-3000:]}")
    return json.loads(line[-1][2:])


def gw40_files(work: Path) -> tuple[Path, Path]:
    """The issue's 1M-transition GridWorld40 walks, written in the episode layout and in the flat layout."""
    old, flat = work / "gw40_1m_episodes.hdf5", work / "gw40_1m_flat.hdf5"
    if not flat.exists():
        child(f"""
from madrep.collect import collect
from madrep.collect.core import CollectConfig
collect({GW40!r}, {str(flat)!r}, CollectConfig(episodes=20000, max_steps=50), progress=False)
out = {{}}
""")
    if not old.exists():
        child(f"""
from madrep.data import load_dataset, write_dataset
write_dataset(load_dataset({str(flat)!r}), {str(old)!r}, format='hdf5', layout='episodes')
out = {{}}
""")
    return old, flat


def section_load(args: argparse.Namespace) -> None:
    old, flat = gw40_files(Path(args.workdir))
    rows = []
    for name, path in (("episode layout", old), ("flat layout", flat)):
        repeats = 1 if name == "episode layout" else 5
        for mmap in ((False,) if name == "episode layout" else (False, True)):
            r = child(f"""
import gymnasium  # imported by the first validation: not part of reading
from madrep.data import load_dataset
t = float('inf')
for _ in range({repeats}):
    t0 = time.perf_counter(); ds = load_dataset({str(path)!r}, mmap={mmap}); t = min(t, time.perf_counter() - t0)
nbytes = sum(getattr(ds, k).nbytes for k in ('observations', 'actions', 'rewards', 'terminations', 'truncations', 'step_offsets'))
out = {{'s': t, 'array_mb': nbytes / 1e6, 'steps': ds.n_steps}}
""")
            rows.append((f"madrep load_dataset, {name}" + (", mmap" if mmap else ""), r))
        r = child(f"""
import h5py, numpy as np
t = float('inf')
for _ in range({repeats}):
    t0 = time.perf_counter()
    with h5py.File({str(path)!r}, 'r') as f:
        if 'step_offsets' in f:
            arrays = {{k: f[k][()] for k in f.keys()}}
        else:
            arrays = {{k: [f[g][k][()] for g in f.keys()] for k in ('observations', 'actions', 'rewards', 'terminations', 'truncations')}}
    t = min(t, time.perf_counter() - t0)
out = {{'s': t}}
""")
        rows.append((f"h5py, every array, {name}", r))
    size = {p: p.stat().st_size / 1e6 for p in (old, flat)}
    print(f"1M-transition GridWorld40 walks ({rows[0][1]['steps']} steps, arrays {rows[0][1]['array_mb']:.1f} MB; "
          f"files: episode layout {size[old]:.1f} MB, flat {size[flat]:.1f} MB)")
    for name, r in rows:
        print(f"  {name:44s} {r['s']:8.3f} s   peak RSS {r['peak_rss_mb']:7.1f} MB")
    print("  (episode layout: one read; flat layout: best of 5 in one process; madrep's times include validate_dataset)")
    base = child("out = {}\nimport numpy, h5py, gymnasium, madrep.data")["peak_rss_mb"]
    print(f"  (an interpreter with numpy, h5py, gymnasium and madrep.data imported: {base:.1f} MB)")


def section_collect(args: argparse.Namespace) -> None:
    work = Path(args.workdir)
    r = child(f"""
from madrep.collect import collect
from madrep.collect.core import CollectConfig
from madrep.data import load_dataset, write_dataset
t = time.perf_counter()
res = collect({GW40!r}, {str(work / 'collect_bench.hdf5')!r}, CollectConfig(episodes={args.episodes}, max_steps=50), progress=False, overwrite=True)
total = time.perf_counter() - t
ds = load_dataset({str(work / 'collect_bench.hdf5')!r})
t = time.perf_counter(); write_dataset(ds, {str(work / 'collect_bench_eps.hdf5')!r}, format='hdf5', layout='episodes', overwrite=True)
eps = time.perf_counter() - t
t = time.perf_counter(); write_dataset(ds, {str(work / 'collect_bench_flat.hdf5')!r}, format='hdf5', overwrite=True)
flat = time.perf_counter() - t
out = {{'steps': res.summary['steps'], 'step_s': res.summary['seconds'], 'total_s': total, 'write_flat_s': flat, 'write_episodes_s': eps}}
""")
    print(f"collect {GW40}, {args.episodes} random walks x 50 steps ({r['steps']} steps)")
    print(f"  stepping (collect's own 'seconds')        {r['step_s']:8.2f} s")
    print(f"  whole collect call (stepping + flat write) {r['total_s']:8.2f} s")
    print(f"  write_dataset, flat layout (now)          {r['write_flat_s']:8.2f} s")
    print(f"  write_dataset, episode layout (before)    {r['write_episodes_s']:8.2f} s")


def nine_dataset(work: Path, name: str, env: tuple[str, dict], episodes: int, steps: int | None = None) -> Path:
    p = work / name
    if not p.exists():
        child(f"""
from madrep.collect import collect
from madrep.collect.core import CollectConfig
collect({env[0]!r}, {str(p)!r}, CollectConfig(episodes={episodes}, max_steps={steps!r}), env_kwargs={env[1]!r}, progress=False)
out = {{}}
""")
    return p


def train(dataset: Path, out: Path, env: tuple[str, dict], steps: int, nproc: int, extra: list[str]) -> dict:
    """train-embedding (torchrun with nproc > 1); the run's summary and last metrics row."""
    cmd = ([str(Path(PY).with_name("torchrun")), "--nproc-per-node", str(nproc), "-m", "madrep"] if nproc > 1 else [PY, "-m", "madrep"])
    cmd += ["train-embedding", str(dataset), "--out", str(out), "--overwrite", "--steps", str(steps), "--quiet",
            "--eval-env", env[0], "--eval-env-kwargs", json.dumps(env[1]), "--eval-every", str(steps), *extra]
    t = time.perf_counter()
    res = subprocess.run(["/usr/bin/time", "-f", "@@rss %M"] + cmd, capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall = time.perf_counter() - t
    if res.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{res.stderr[-3000:]}")
    rss = [int(x.split()[1]) for x in res.stderr.splitlines() if x.startswith("@@rss")]
    summary = json.loads((out / "summary.json").read_text())
    return {**summary, "wall_s": wall, "peak_rss_mb": (rss[-1] / 1024) if rss else float("nan")}


def section_ddp(args: argparse.Namespace) -> None:
    work = Path(args.workdir)
    for label, env, eps, max_steps in (("NineRooms0", NINE, 1000, None), ("CliffWalking", CLIFF, 1000, None)):
        data = nine_dataset(work, f"{label.lower()}_{eps}.hdf5", env, eps, max_steps)
        one = train(data, work / f"ddp_{label}_1", env, args.steps, 1, [])
        two = train(data, work / f"ddp_{label}_2", env, args.steps // 2, 2, [])
        print(f"{label} ({eps} random walks), {args.steps * 512} pairs seen in both runs:")
        for name, r in (("1 process,  batch 512", one), ("2 processes, 2 x 512", two)):
            print(f"  {name}: steps {r['steps']:5d}  train {r['train_time_s']:6.1f} s  "
                  f"{r['steps'] * r['global_batch'] / r['train_time_s']:8.0f} pairs/s  Pearson {r['eval_pearson']:.4f}  "
                  f"ratio CV {r['eval_ratio_cv']:.4f}  wall {r['wall_s']:5.1f} s")
        print(f"  Pearson difference (2 - 1): {two['eval_pearson'] - one['eval_pearson']:+.4f}")


def section_big(args: argparse.Namespace) -> None:
    work = Path(args.workdir)
    data = nine_dataset(work, "ninerooms_10m.hdf5", NINE, 100_000, 100)
    r = train(data, work / "big_run", NINE, args.steps, 1, ["--checkpoint-every", str(10 * args.steps)])
    print(f"NineRooms0, 100 000 random walks x 100 steps ({data.stat().st_size / 1e6:.0f} MB file), {args.steps} steps:")
    print(f"  peak RSS {r['peak_rss_mb']:.0f} MB   setup {r['setup_s']:.1f} s   train {r['train_time_s']:.1f} s   "
          f"wall {r['wall_s']:.1f} s   Pearson {r['eval_pearson']:.4f}   ratio CV {r['eval_ratio_cv']:.4f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("section", choices=("load", "collect", "ddp", "big", "all"))
    ap.add_argument("--workdir", default="/tmp/scale", help="where datasets and runs are kept (default /tmp/scale)")
    ap.add_argument("--steps", type=int, default=None, help="gradient steps (ddp: of the 1-process run, default 3000; big: default 300)")
    ap.add_argument("--episodes", type=int, default=20000, help="collect: random walks (default 20000)")
    args = ap.parse_args()
    Path(args.workdir).mkdir(parents=True, exist_ok=True)
    for name in (("load", "collect", "ddp", "big") if args.section == "all" else (args.section,)):
        a = argparse.Namespace(**vars(args))
        a.steps = args.steps or {"ddp": 3000, "big": 300}.get(name, 0)
        globals()[f"section_{name}"](a)


if __name__ == "__main__":
    main()
