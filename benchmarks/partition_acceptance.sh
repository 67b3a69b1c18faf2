#!/usr/bin/env bash
# Acceptance figures of compression functions, MAD centroid partitions and bottlenecks (issue 5).
# Full budgets; prints every table. Usage: bash benchmarks/partition_acceptance.sh [OUT_DIR]
# Takes ~15 min of one CPU core (more on a loaded machine).
set -euo pipefail
OUT=${1:-runs/partition-acceptance}
mkdir -p "$OUT"
q="--quiet"

echo "== NineRooms0, 9 regions, 1000 random trajectories (Fig. 6.2) =="
madrep collect --env madrep/NineRooms0-v0 --policy random --episodes 1000 --out "$OUT/nine.hdf5" --format hdf5 --overwrite $q >/dev/null
madrep train-compression "$OUT/nine.hdf5" --regions 9 --out "$OUT/comp-nine" --overwrite $q
madrep eval partition "$OUT/comp-nine" --env madrep/NineRooms0-v0 --report "$OUT/comp-nine.json" --plots "$OUT/comp-nine"

echo "== KeyDoor0, 2 regions, 1000 random trajectories from (1, 1) (Fig. 6.1) =="
madrep collect --env madrep/KeyDoor0-v0 --policy random --episodes 1000 --out "$OUT/keydoor0.hdf5" --format hdf5 --overwrite $q >/dev/null
madrep train-compression "$OUT/keydoor0.hdf5" --regions 2 --out "$OUT/comp-keydoor0" --overwrite $q ${KEYDOOR_OPTS:---w-h 0.2}
madrep eval partition "$OUT/comp-keydoor0" --env madrep/KeyDoor0-v0 --report "$OUT/comp-keydoor0.json" --plots "$OUT/comp-keydoor0"

echo "== Fig. 6.3: error against replay-memory size, NineRooms0 =="
madrep eval compression-curve --env madrep/NineRooms0-v0 --sizes 50,100,200,500,1000 --seeds 3 --out "$OUT/curve" $q

echo "== MAD centroid partition and bottlenecks, four-room task (learned MAD) =="
madrep collect --env madrep/FourRooms-v0 --env-kwargs '{"goal": null, "random_start": true}' --policy random --episodes 500 \
  --out "$OUT/four.hdf5" --format hdf5 --overwrite $q >/dev/null
madrep train-embedding "$OUT/four.hdf5" --out "$OUT/emb-four" --overwrite $q >/dev/null
madrep eval partition --embedding "$OUT/emb-four" --dataset "$OUT/four.hdf5" --distance-threshold 4 --env madrep/FourRooms-v0 \
  --env-kwargs '{"goal": null}' --report "$OUT/centroid-four.json" --plots "$OUT/centroid-four"
madrep eval bottleneck --embedding "$OUT/emb-four" --env madrep/FourRooms-v0 --env-kwargs '{"goal": null}' \
  --report "$OUT/bn-four.json" --plots "$OUT/bn-four"
madrep eval bottleneck --embedding "$OUT/emb-four" --env madrep/FourRooms-v0 --env-kwargs '{"goal": null}' --ranking betweenness \
  --report "$OUT/bn-four-betweenness.json" --plots "$OUT/bn-four-betweenness"

echo "== Bottlenecks, KeyDoorGridWorld (Fig. 7.2, learned MAD) =="
madrep collect --env madrep/KeyDoorGridWorld-v0 --env-kwargs '{"random_start": true}' --policy random --episodes 500 \
  --out "$OUT/kdgw.hdf5" --format hdf5 --overwrite $q >/dev/null
madrep train-embedding "$OUT/kdgw.hdf5" --out "$OUT/emb-kdgw" --overwrite $q >/dev/null
madrep eval bottleneck --embedding "$OUT/emb-kdgw" --env madrep/KeyDoorGridWorld-v0 --report "$OUT/bn-kdgw.json" --plots "$OUT/bn-kdgw"

echo "== MountainCar, 20 regions (Fig. 6.7) =="
madrep collect --env MountainCar-v0 --policy ${MC_POLICY:-random} --episodes 200 --out "$OUT/mc.hdf5" --format hdf5 --overwrite $q >/dev/null
madrep train-compression "$OUT/mc.hdf5" --regions 20 --out "$OUT/comp-mc" --w-h 2 --w-d 0.1 --overwrite $q
madrep eval partition "$OUT/comp-mc" --dataset "$OUT/mc.hdf5" --report "$OUT/comp-mc.json" --plots "$OUT/comp-mc"
