#!/usr/bin/env bash
# The main job, end to end on a fresh machine (bootstraps .venv first):
#   collect random walks on NineRooms0 -> learn a MAD embedding -> evaluate it against exact MAD
#   -> partition the state space and rank bottleneck states from the learned distance.
# Prints every number it computes and writes plots to demo_out/plots/. About 3-5 minutes on 2 CPU cores.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
# shellcheck disable=SC1091
. "${MADREP_VENV:-.venv}/bin/activate"
export MPLBACKEND=Agg
OUT=${DEMO_OUT:-demo_out}
ENV=madrep/NineRooms0-v0
SEED=${SEED:-0}
mkdir -p "$OUT"
run() { echo; echo "\$ $*"; "$@"; }

run madrep collect --env "$ENV" --policy random --episodes 300 --max-steps 100 \
    --env-kwargs '{"random_start": true, "goal": null}' \
    --out "./$OUT/ninerooms-random-v0" --overwrite --seed "$SEED" --quiet
run madrep datasets show "./$OUT/ninerooms-random-v0"
run madrep train-embedding "./$OUT/ninerooms-random-v0" --out "$OUT/mad-run" --overwrite \
    --eval-env "$ENV" --seed "$SEED" --quiet
run madrep eval mad "$OUT/mad-run" --env "$ENV" --report "$OUT/mad-report.json" --plots "$OUT/plots" --seed "$SEED"
run madrep eval partition --embedding "$OUT/mad-run" --dataset "./$OUT/ninerooms-random-v0" --distance-threshold 5 --env "$ENV" \
    --report "$OUT/centroid-partition-report.json" --plots "$OUT/plots/centroids"
run madrep train-compression "./$OUT/ninerooms-random-v0" --regions 9 --out "$OUT/compression-run" --overwrite --seed "$SEED" --quiet
run madrep eval partition "$OUT/compression-run" --env "$ENV" \
    --report "$OUT/compression-partition-report.json" --plots "$OUT/plots/compression"
run madrep eval bottleneck --embedding "$OUT/mad-run" --env "$ENV" \
    --report "$OUT/bottleneck-report.json" --plots "$OUT/plots" --seed "$SEED"
echo
echo "demo done: reports in $OUT/*.json, plots in $OUT/plots/"
find "$OUT/plots" -name '*.png' | sort
