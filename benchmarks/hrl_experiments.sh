#!/usr/bin/env bash
# Thesis Figs 6.5, 6.6 (HRL / HRL-TRANSFER vs DDQN-PER on KeyDoor, NineRooms2, NineRooms3) and Figs 7.4, 7.5
# (Skill-SMDP vs FLAT on EmptyGridWorld, KeyDoorGridWorld), at the budgets set below (the thesis: 100000 steps x 5 seeds).
# Usage: bash benchmarks/hrl_experiments.sh [OUT_DIR] [GROUP ...]   groups: partitions keydoor nine3 ch7 nine2 sil
# Budgets: SEEDS_KD, STEPS_KD, SEEDS_NR, STEPS_NR (NineRooms3), STEPS_TASK, STEPS_PRE, SEEDS_NR2, STEPS_NR2, SEEDS_CH7, STEPS_EMPTY, STEPS_KDGW.
set -euo pipefail
OUT=${1:-runs/hrl}; shift || true
GROUPS_=${*:-partitions keydoor nine3 ch7 nine2 sil}
M=${MADREP:-madrep}
mkdir -p "$OUT"
SEEDS_KD=${SEEDS_KD:-5}; STEPS_KD=${STEPS_KD:-6000}
SEEDS_NR=${SEEDS_NR:-5}; STEPS_NR=${STEPS_NR:-20000}; STEPS_TASK=${STEPS_TASK:-3000}; STEPS_PRE=${STEPS_PRE:-5000}
SEEDS_NR2=${SEEDS_NR2:-5}; STEPS_NR2=${STEPS_NR2:-10000}
SEEDS_CH7=${SEEDS_CH7:-2}; STEPS_EMPTY=${STEPS_EMPTY:-15000}; STEPS_KDGW=${STEPS_KDGW:-10000}

agent() {  # agent env seed steps out [options...]
  local a=$1 e=$2 s=$3 n=$4 o=$5; shift 5
  local t0=$(date +%s)
  $M train-agent --agent "$a" --env "$e" --seed "$s" --steps "$n" --out "$o" --overwrite -q "$@" > "$o.log"
  echo "$(date -u +%H:%M:%S) $a $e seed $s steps $n: $(( $(date +%s) - t0 )) s"
}

for g in $GROUPS_; do case $g in
partitions)  # Fig. 6.1 / 6.2 partitions the HRL agents use (learned compression functions, §6.2.1)
  $M collect --env madrep/NineRooms0-v0 --policy random --episodes 1000 --out "$OUT/nine.hdf5" --format hdf5 --overwrite -q >/dev/null
  $M train-compression "$OUT/nine.hdf5" --regions 9 --out "$OUT/comp-nine" --overwrite -q >/dev/null
  $M collect --env madrep/KeyDoor0-v0 --policy random --episodes 1000 --out "$OUT/keydoor0.hdf5" --format hdf5 --overwrite -q >/dev/null
  $M train-compression "$OUT/keydoor0.hdf5" --regions 2 --w-h 0.2 --out "$OUT/comp-keydoor0" --overwrite -q >/dev/null ;;
keydoor)  # Fig. 6.5
  for s in $(seq 0 $((SEEDS_KD - 1))); do agent hrl KeyDoor-v0 $s $STEPS_KD "$OUT/kd-hrl-$s" --partition "$OUT/comp-keydoor0"; done
  for s in $(seq 0 $((SEEDS_KD - 1))); do agent ddqn-per KeyDoor-v0 $s $STEPS_KD "$OUT/kd-ddqn-$s"; done
  $M eval agents "$OUT"/kd-hrl-? "$OUT"/kd-ddqn-? --report "$OUT/keydoor.json" --plots "$OUT/plots-keydoor" ;;
nine3)  # Fig. 6.6 right
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent hrl NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-hrl-$s" --partition "$OUT/comp-nine"; done
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent ddqn-per NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-ddqn-$s"; done
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent hrl-transfer NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-transfer-$s" --partition "$OUT/comp-nine" \
      --pretrain-steps $STEPS_PRE --task-steps $STEPS_TASK; done
  $M eval agents "$OUT"/nr3-hrl-? "$OUT"/nr3-ddqn-? "$OUT"/nr3-transfer-? --report "$OUT/nine3.json" --plots "$OUT/plots-nine3" ;;
ch7)  # Figs 7.4, 7.5
  for s in $(seq 0 $((SEEDS_CH7 - 1))); do agent skill-smdp EmptyGridWorld-v0 $s $STEPS_EMPTY "$OUT/empty-skill-$s"; agent q EmptyGridWorld-v0 $s $STEPS_EMPTY "$OUT/empty-flat-$s"; done
  $M eval agents "$OUT"/empty-skill-? "$OUT"/empty-flat-? --report "$OUT/empty.json" --plots "$OUT/plots-empty"
  for s in $(seq 0 $((SEEDS_CH7 - 1))); do agent skill-smdp KeyDoorGridWorld-v0 $s $STEPS_KDGW "$OUT/kdgw-skill-$s"; agent q KeyDoorGridWorld-v0 $s $STEPS_KDGW "$OUT/kdgw-flat-$s"; done
  $M eval agents "$OUT"/kdgw-skill-? "$OUT"/kdgw-flat-? --report "$OUT/kdgw.json" --plots "$OUT/plots-kdgw" ;;
nine2)  # Fig. 6.6 middle
  for s in $(seq 0 $((SEEDS_NR2 - 1))); do agent hrl NineRooms2-v0 $s $STEPS_NR2 "$OUT/nr2-hrl-$s" --partition "$OUT/comp-nine"; done
  for s in $(seq 0 $((SEEDS_NR2 - 1))); do agent ddqn-per NineRooms2-v0 $s $STEPS_NR2 "$OUT/nr2-ddqn-$s"; done
  $M eval agents "$OUT"/nr2-hrl-? "$OUT"/nr2-ddqn-? --report "$OUT/nine2.json" --plots "$OUT/plots-nine2" ;;
sil)  # the SIL baseline of Figs 6.5, 6.6 (then every comparison again, with it)
  for s in $(seq 0 $((SEEDS_KD - 1))); do agent sil KeyDoor-v0 $s $STEPS_KD "$OUT/kd-sil-$s"; done
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent sil NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-sil-$s"; done
  for s in $(seq 0 $((SEEDS_NR2 - 1))); do agent sil NineRooms2-v0 $s $STEPS_NR2 "$OUT/nr2-sil-$s"; done
  $M eval agents "$OUT"/kd-hrl-? "$OUT"/kd-ddqn-? "$OUT"/kd-sil-? --report "$OUT/keydoor.json" --plots "$OUT/plots-keydoor"
  $M eval agents "$OUT"/nr3-hrl-? "$OUT"/nr3-ddqn-? "$OUT"/nr3-transfer-? "$OUT"/nr3-sil-? --report "$OUT/nine3.json" --plots "$OUT/plots-nine3"
  $M eval agents "$OUT"/nr2-hrl-? "$OUT"/nr2-ddqn-? "$OUT"/nr2-sil-? --report "$OUT/nine2.json" --plots "$OUT/plots-nine2" ;;
*) echo "unknown group $g" >&2; exit 2 ;;
esac; done
