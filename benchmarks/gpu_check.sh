#!/usr/bin/env bash
# GPU check (issue 15): on a CUDA machine, one command trains on the GPU, compares its throughput
# with the CPU's, tries --amp, and plans on the GPU.
#
#   bash benchmarks/gpu_check.sh [WORKDIR]        # default WORKDIR: ${OUT:-/tmp}/madrep-gpu-check
#
# Needs a python with torch built for CUDA and madrep's dependencies ($PYTHON, default: python3).
# Prints one table: device, card, steps/s and pairs/s of train-embedding on cpu / cuda / cuda --amp,
# Pearson of each against exact MAD, train-dynamics on cuda, eval plan-dist on cpu and cuda (success
# rate and seconds). Budgets are small (about 5 minutes on an H100 host); every figure is measured.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
WORK=${1:-${OUT:-/tmp}/madrep-gpu-check}
mkdir -p "$WORK"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" MPLBACKEND=Agg
m() { "$PY" -m madrep "$@"; }

"$PY" - <<'EOF'
import torch
assert torch.cuda.is_available(), "gpu_check.sh: no CUDA device visible to torch " + torch.__version__
print(f"torch {torch.__version__}, CUDA {torch.version.cuda}, {torch.cuda.device_count()} device(s): {torch.cuda.get_device_name(0)}")
EOF

NINE="$WORK/ninerooms.hdf5"
G40="$WORK/gw40.hdf5"
[ -f "$NINE" ] || m collect --env madrep/NineRooms0-v0 --env-kwargs '{"random_start": true}' --episodes 1000 --out "$NINE" --quiet >/dev/null
[ -f "$G40" ] || m collect --env madrep/GridWorld40-v0 --episodes 2000 --max-steps 50 --out "$G40" --quiet >/dev/null

STEPS=${GPU_CHECK_STEPS:-2000}
for dev in cpu cuda cuda-amp; do
  flags=(--device "${dev%-amp}")
  [ "$dev" = cuda-amp ] && flags+=(--amp)
  m train-embedding "$NINE" --out "$WORK/emb-$dev" --overwrite --steps "$STEPS" --batch-size 2048 --quiet \
    --eval-env madrep/NineRooms0-v0 --eval-env-kwargs '{"random_start": true}' --eval-every "$STEPS" "${flags[@]}" >/dev/null
done
# Plan-Dist on GridWorld40: embedding and dynamics trained on the GPU, planning on the CPU and the GPU
m train-embedding "$G40" --out "$WORK/g40-emb" --overwrite --objective thesis-ch8 --steps 3000 --device cuda --quiet >/dev/null
m train-dynamics "$G40" --embedding "$WORK/g40-emb" --out "$WORK/g40-dyn" --overwrite --steps 3000 --device cuda --quiet >/dev/null
for dev in cpu cuda; do
  t0=$(date +%s.%N)
  m eval plan-dist --embedding "$WORK/g40-emb" --dynamics "$WORK/g40-dyn" --env madrep/GridWorld40-v0 --episodes 32 \
    --n-sequences 4096 --horizon 10 --device "$dev" --report "$WORK/plan-$dev.json" -q >/dev/null
  echo "$t0 $(date +%s.%N)" > "$WORK/plan-$dev.time"
done

"$PY" - "$WORK" <<'EOF'
import json, sys
from pathlib import Path
w = Path(sys.argv[1])
print(f"{'run':28s} {'device':34s} {'steps/s':>9s} {'pairs/s':>11s} {'pearson':>8s}")
for dev in ("cpu", "cuda", "cuda-amp"):
    s = json.loads((w / f"emb-{dev}" / "summary.json").read_text())
    print(f"{'train-embedding ' + dev:28s} {s['device']:34s} {s['steps'] / s['train_time_s']:9.1f} "
          f"{s['steps'] * s['global_batch'] / s['train_time_s']:11.0f} {s.get('eval_pearson', float('nan')):8.4f}")
d = json.loads((w / "g40-dyn" / "summary.json").read_text())
print(f"train-dynamics cuda          {d['device']:34s} val_mse_1 {d['val_mse_1']:.4g}")
for dev in ("cpu", "cuda"):
    r = json.loads((w / f"plan-{dev}.json").read_text())
    t0, t1 = map(float, (w / f"plan-{dev}.time").read_text().split())
    t = t1 - t0
    print(f"eval plan-dist {dev:5s}         success {r['success_rate']:.3f}  {t:6.1f} s for 32 episodes (N 4096, H 10)")
EOF
