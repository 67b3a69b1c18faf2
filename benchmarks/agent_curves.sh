#!/bin/bash
# Fixed-seed short runs of every train-agent agent; prints the sha256 of each curve.csv and option_graph.json.
# Run before and after a change that must not change behaviour (a rename, a restructuring): the two lists are equal.
#   bash benchmarks/agent_curves.sh OUT        (MADREP="python -m madrep" to use a checkout without installing)
set -e
OUT=${1:?usage: agent_curves.sh OUT}; mkdir -p "$OUT"
M=${MADREP:-madrep}
run() {  # name [train-agent options...]
  local name=$1; shift
  $M train-agent -q --overwrite "$@" --out "$OUT/$name" > /dev/null
  echo "$name $(sha256sum "$OUT/$name/curve.csv" | cut -c1-64) $(sha256sum "$OUT/$name/option_graph.json" | cut -c1-64)"
}
run hrl --agent hrl --partition known --env madrep/NineRooms2-v0 --steps 3000 --seed 1
run hrl-transfer --agent hrl-transfer --partition known --env madrep/NineRooms2-v0 --steps 1000 --pretrain-steps 500 \
  --transfer madrep/NineRooms1-v0 --task-steps 500 --seed 1
run ddqn-per --agent ddqn-per --env madrep/NineRooms2-v0 --steps 3000 --seed 1
run q --agent q --env madrep/NineRooms2-v0 --steps 5000 --seed 1
run skill-smdp --agent skill-smdp --env madrep/EmptyGridWorld-v0 --steps 2000 --seed 1
run skill-smdp-x --agent skill-smdp --env madrep/EmptyGridWorld-v0 --steps 2000 --seed 1 --option-batch-size 64 --mad-batch-size 64 \
  --distance-threshold 5
run sil --agent sil --env madrep/KeyDoorTreasure1-v0 --steps 3000 --seed 1
run sil-x --agent sil --env madrep/KeyDoorTreasure1-v0 --steps 3000 --seed 1 --sil-batch-size 128
run sil-exp --agent sil-exp --env madrep/KeyDoorTreasure1-v0 --steps 3000 --seed 1
run invariant-hrl --agent invariant-hrl --env madrep/KeyDoorTreasure1-v0 --env-kwargs '{"sparse": true}' --steps 3000 --seed 1
