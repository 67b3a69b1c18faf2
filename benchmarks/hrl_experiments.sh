#!/usr/bin/env bash
# Thesis Figs 6.5, 6.6 (HRL / HRL-TRANSFER vs DDQN-PER on KeyDoor, NineRooms2, NineRooms3) and Figs 7.4, 7.5
# (Skill-SMDP vs FLAT on EmptyGridWorld, KeyDoorGridWorld), at the budgets set below (the thesis: 100000 steps x 5 seeds).
# Ch. 5 (group ch5): Figs 5.3, 5.4 (KeyDoorTreasure1/2 x {all objects, sparse} x {invariant-hrl, sil, sil-exp}) and
# Fig. 5.6 (transfer KeyDoorTreasure1 -> 2: invariant-hrl keeping regions and options, sil-exp with its replay cleared).
# Usage: bash benchmarks/hrl_experiments.sh [OUT_DIR] [GROUP ...]   groups: partitions keydoor nine3 ch7 nine2 sil ch5 ch5raw raw nine3full mz mzrandom
# (mz: Fig. 5.5, HRL vs HRL-CO (invariant-hrl without / with --controllability) in Montezuma's first room, SEEDS_MZ x STEPS_MZ, timed;
#  mzrandom: the same with the thesis' random manager ties, --manager-ties random)
# (nine3full: the 5-seed NineRooms3 comparison of HRL, DDQN-PER, HRL-TRANSFER and SIL, timed; JOBS=2 runs two agents at a time)
# (raw: DDQN-PER on the raw scaled (x, y), --input-bins none, on NineRooms2/3; ch5raw: the KeyDoorTreasure1 sparse runs of ch5
# with --input-bins none; the others run the defaults, radial-basis inputs)
# Budgets: STEPS_CH5, STEPS_CH5_2 (KeyDoorTreasure2 and the second task of the transfer), STEPS_CH5_SPARSE1, SEEDS_CH5_SPARSE1, SEEDS_CH5_BASE1, SEEDS_CH5_INV, SEEDS_CH5_BASE, SEEDS_CH5_TR_INV, SEEDS_CH5_TR_BASE,
# SEEDS_MZ, STEPS_MZ, SKIP_DONE=1 (keep runs that have a summary.json), SEEDS_KD, STEPS_KD, SEEDS_NR, STEPS_NR (NineRooms3), STEPS_TASK, STEPS_PRE, SEEDS_NR2, STEPS_NR2, SEEDS_CH7, STEPS_EMPTY, STEPS_KDGW, SKILL_EMPTY_ARGS.
set -euo pipefail
OUT=${1:-runs/hrl}; shift || true
GROUPS_=${*:-partitions keydoor nine3 ch7 nine2 sil}
M=${MADREP:-madrep}
mkdir -p "$OUT"
SEEDS_KD=${SEEDS_KD:-5}; STEPS_KD=${STEPS_KD:-6000}
SEEDS_NR=${SEEDS_NR:-5}; STEPS_NR=${STEPS_NR:-20000}; STEPS_TASK=${STEPS_TASK:-3000}; STEPS_PRE=${STEPS_PRE:-5000}
SEEDS_NR2=${SEEDS_NR2:-5}; STEPS_NR2=${STEPS_NR2:-10000}
STEPS_CH5=${STEPS_CH5:-20000}; STEPS_CH5_2=${STEPS_CH5_2:-30000}; STEPS_CH5_SPARSE1=${STEPS_CH5_SPARSE1:-20000}; SEEDS_CH5_SPARSE1=${SEEDS_CH5_SPARSE1:-5}; SEEDS_CH5_BASE1=${SEEDS_CH5_BASE1:-5}
SEEDS_CH5_INV=${SEEDS_CH5_INV:-3}; SEEDS_CH5_BASE=${SEEDS_CH5_BASE:-3}; SEEDS_CH5_TR_INV=${SEEDS_CH5_TR_INV:-3}; SEEDS_CH5_TR_BASE=${SEEDS_CH5_TR_BASE:-3}
SEEDS_MZ=${SEEDS_MZ:-5}; STEPS_MZ=${STEPS_MZ:-400000}
SEEDS_CH7=${SEEDS_CH7:-5}; STEPS_EMPTY=${STEPS_EMPTY:-80000}; STEPS_KDGW=${STEPS_KDGW:-30000}
SKILL_EMPTY_ARGS=${SKILL_EMPTY_ARGS:---refine farthest --option-updates 100}  # ch7: Skill-SMDP options on EmptyGridWorld (see README)

agent() {  # agent env seed steps out [options...]; with JOBS > 1 in the background, at most JOBS at a time
  if [ "${JOBS:-1}" -gt 1 ]; then  # (each `eval agents` below waits for them first: its globs must see every run)
    while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n; done
    run_agent "$@" &
  else
    run_agent "$@"
  fi
}

run_agent() {
  local a=$1 e=$2 s=$3 n=$4 o=$5; shift 5
  local t0=$(date +%s)
  if [ "${SKIP_DONE:-0}" = 1 ] && [ -f "$o/summary.json" ]; then echo "kept $o"; return; fi
  $M train-agent --agent "$a" --env "$e" --seed "$s" --steps "$n" --out "$o" --overwrite -q "$@" > "$o.log"
  echo "$(date -u +%H:%M:%S) $a $e seed $s steps $n: $(( $(date +%s) - t0 )) s"
}

mz_fig55() {  # prefix [invariant-hrl options...]: Fig. 5.5, HRL-CO vs HRL in Montezuma's first room, SEEDS_MZ x STEPS_MZ, timed
  local p=$1; shift
  local t_all=$(date +%s)
  for s in $(seq 0 $((SEEDS_MZ - 1))); do
    agent invariant-hrl madrep/MontezumaRoom1-v0 $s $STEPS_MZ "$OUT/$p-co-$s" --cell 16 --controllability "$@"
    agent invariant-hrl madrep/MontezumaRoom1-v0 $s $STEPS_MZ "$OUT/$p-hrl-$s" --cell 16 "$@"
  done
  wait; $M eval agents "$OUT"/$p-co-? "$OUT"/$p-hrl-? --window 20 --report "$OUT/$p.json" --plots "$OUT/plots-$p" > "$OUT/$p.txt"
  echo "$p: $SEEDS_MZ seeds x 2 agents x $STEPS_MZ steps, JOBS=${JOBS:-1}: $(( $(date +%s) - t_all )) s wall"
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
  wait; $M eval agents "$OUT"/kd-hrl-? "$OUT"/kd-ddqn-? --report "$OUT/keydoor.json" --plots "$OUT/plots-keydoor" ;;
nine3)  # Fig. 6.6 right
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent hrl NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-hrl-$s" --partition "$OUT/comp-nine"; done
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent ddqn-per NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-ddqn-$s"; done
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent hrl-transfer NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-transfer-$s" --partition "$OUT/comp-nine" \
      --pretrain-steps $STEPS_PRE --task-steps $STEPS_TASK; done
  wait; $M eval agents "$OUT"/nr3-hrl-? "$OUT"/nr3-ddqn-? "$OUT"/nr3-transfer-? --report "$OUT/nine3.json" --plots "$OUT/plots-nine3" ;;
ch7)  # Figs 7.4, 7.5
  for s in $(seq 0 $((SEEDS_CH7 - 1))); do agent skill-smdp EmptyGridWorld-v0 $s $STEPS_EMPTY "$OUT/empty-skill-$s" $SKILL_EMPTY_ARGS; agent q EmptyGridWorld-v0 $s $STEPS_EMPTY "$OUT/empty-flat-$s"; done
  wait; $M eval agents "$OUT"/empty-skill-? "$OUT"/empty-flat-? --report "$OUT/empty.json" --plots "$OUT/plots-empty"
  for s in $(seq 0 $((SEEDS_CH7 - 1))); do agent skill-smdp KeyDoorGridWorld-v0 $s $STEPS_KDGW "$OUT/kdgw-skill-$s"; agent q KeyDoorGridWorld-v0 $s $STEPS_KDGW "$OUT/kdgw-flat-$s"; done
  wait; $M eval agents "$OUT"/kdgw-skill-? "$OUT"/kdgw-flat-? --report "$OUT/kdgw.json" --plots "$OUT/plots-kdgw" ;;
nine2)  # Fig. 6.6 middle
  for s in $(seq 0 $((SEEDS_NR2 - 1))); do agent hrl NineRooms2-v0 $s $STEPS_NR2 "$OUT/nr2-hrl-$s" --partition "$OUT/comp-nine"; done
  for s in $(seq 0 $((SEEDS_NR2 - 1))); do agent ddqn-per NineRooms2-v0 $s $STEPS_NR2 "$OUT/nr2-ddqn-$s"; done
  wait; $M eval agents "$OUT"/nr2-hrl-? "$OUT"/nr2-ddqn-? --report "$OUT/nine2.json" --plots "$OUT/plots-nine2" ;;
raw)  # DDQN-PER without the radial-basis input features (--input-bins none)
  for s in $(seq 0 $((SEEDS_NR2 - 1))); do agent ddqn-per NineRooms2-v0 $s $STEPS_NR2 "$OUT/nr2-ddqn-raw-$s" --input-bins none; done
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent ddqn-per NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-ddqn-raw-$s" --input-bins none; done
  wait; $M eval agents "$OUT"/nr2-ddqn-raw-? --report "$OUT/nine2-ddqn-raw.json"
  wait; $M eval agents "$OUT"/nr3-ddqn-raw-? --report "$OUT/nine3-ddqn-raw.json" ;;
sil)  # the SIL baseline of Figs 6.5, 6.6 (then every comparison again, with it)
  for s in $(seq 0 $((SEEDS_KD - 1))); do agent sil KeyDoor-v0 $s $STEPS_KD "$OUT/kd-sil-$s"; done
  for s in $(seq 0 $((SEEDS_NR - 1))); do agent sil NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-sil-$s"; done
  for s in $(seq 0 $((SEEDS_NR2 - 1))); do agent sil NineRooms2-v0 $s $STEPS_NR2 "$OUT/nr2-sil-$s"; done
  wait; $M eval agents "$OUT"/kd-hrl-? "$OUT"/kd-ddqn-? "$OUT"/kd-sil-? --report "$OUT/keydoor.json" --plots "$OUT/plots-keydoor"
  wait; $M eval agents "$OUT"/nr3-hrl-? "$OUT"/nr3-ddqn-? "$OUT"/nr3-transfer-? "$OUT"/nr3-sil-? --report "$OUT/nine3.json" --plots "$OUT/plots-nine3"
  wait; $M eval agents "$OUT"/nr2-hrl-? "$OUT"/nr2-ddqn-? "$OUT"/nr2-sil-? --report "$OUT/nine2.json" --plots "$OUT/plots-nine2" ;;
ch5)  # Figs 5.3, 5.4 (KeyDoorTreasure1 sparse at STEPS_CH5_SPARSE1, dense at STEPS_CH5, KeyDoorTreasure2 at STEPS_CH5_2), 5.6
  for w in 1 2; do for sp in true false; do
    tag=kdt$w-$([ $sp = true ] && echo sparse || echo dense)
    ni=$SEEDS_CH5_INV; nb=$SEEDS_CH5_BASE; n=$([ $w = 1 ] && echo $STEPS_CH5 || echo $STEPS_CH5_2)
    if [ $w = 1 ] && [ $sp = true ]; then ni=$SEEDS_CH5_SPARSE1; nb=$SEEDS_CH5_BASE1; n=$STEPS_CH5_SPARSE1; fi
    for s in $(seq 0 $((ni - 1))); do agent invariant-hrl KeyDoorTreasure$w-v0 $s $n "$OUT/$tag-inv-$s" --env-kwargs "{\"sparse\": $sp}"; done
    for a in sil sil-exp; do for s in $(seq 0 $((nb - 1))); do agent $a KeyDoorTreasure$w-v0 $s $n "$OUT/$tag-$a-$s" --env-kwargs "{\"sparse\": $sp}"; done; done
    wait; $M eval agents "$OUT/$tag"-inv-? "$OUT/$tag"-sil-? "$OUT/$tag"-sil-exp-? --window 20 --report "$OUT/$tag.json" --plots "$OUT/plots-$tag" > "$OUT/$tag.txt"
  done; done
  # transfer (Fig. 5.6, all objects rewarded): KeyDoorTreasure1 first, then KeyDoorTreasure2; from scratch = the kdt2-dense runs
  for s in $(seq 0 $((SEEDS_CH5_TR_INV - 1))); do
    agent invariant-hrl KeyDoorTreasure2-v0 $s $STEPS_CH5_2 "$OUT/tr-inv-$s" --transfer KeyDoorTreasure1-v0 --task-steps $STEPS_CH5; done
  for s in $(seq 0 $((SEEDS_CH5_TR_BASE - 1))); do
    agent sil-exp KeyDoorTreasure2-v0 $s $STEPS_CH5_2 "$OUT/tr-sil-exp-$s" --transfer KeyDoorTreasure1-v0 --task-steps $STEPS_CH5; done
  wait; $M eval agents "$OUT"/tr-inv-? "$OUT"/kdt2-dense-inv-? "$OUT"/tr-sil-exp-? "$OUT"/kdt2-dense-sil-exp-? --window 20 --report "$OUT/transfer.json" \
      --plots "$OUT/plots-transfer" > "$OUT/transfer.txt" ;;
ch5raw)  # KeyDoorTreasure1 sparse with the raw scaled inputs of the SIL networks (--input-bins none); reports one per agent
  for a in invariant-hrl sil sil-exp; do
    for s in $(seq 0 $((SEEDS_CH5_SPARSE1 - 1))); do agent $a KeyDoorTreasure1-v0 $s $STEPS_CH5_SPARSE1 "$OUT/kdt1-sparse-raw-$a-$s" --env-kwargs '{"sparse": true}' --input-bins none; done
    wait; $M eval agents "$OUT"/kdt1-sparse-raw-$a-? --window 20 --report "$OUT/kdt1-sparse-raw-$a.json" > "$OUT/kdt1-sparse-raw-$a.txt"
  done ;;
nine3full)  # the "full 5-seed NineRooms3 comparison" (Fig. 6.6 right with SIL), at STEPS_NR steps, timed
  t_all=$(date +%s)
  for s in $(seq 0 $((SEEDS_NR - 1))); do
    agent hrl NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-hrl-$s" --partition "$OUT/comp-nine"
    agent ddqn-per NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-ddqn-$s"
    agent hrl-transfer NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-transfer-$s" --partition "$OUT/comp-nine" --pretrain-steps $STEPS_PRE --task-steps $STEPS_TASK
    agent sil NineRooms3-v0 $s $STEPS_NR "$OUT/nr3-sil-$s"
  done
  wait; $M eval agents "$OUT"/nr3-hrl-? "$OUT"/nr3-ddqn-? "$OUT"/nr3-transfer-? "$OUT"/nr3-sil-? --report "$OUT/nine3.json" --plots "$OUT/plots-nine3"
  echo "nine3full: $SEEDS_NR seeds x 4 agents x $STEPS_NR steps, JOBS=${JOBS:-1}: $(( $(date +%s) - t_all )) s wall" ;;
mz)  # Fig. 5.5: the thesis' 4e5 steps x 5 seeds by default (about 20 min a run on one core)
  mz_fig55 mz ;;
mzrandom)  # Fig. 5.5 with the thesis' manager: epsilon-greedy with random ties (--manager-ties random), not the default visits tie-break
  mz_fig55 mz-rt --manager-ties random ;;
*) echo "unknown group $g" >&2; exit 2 ;;
esac; done
