#!/usr/bin/env bash
# Make the saved reports behind the docs' results pages (docs/results/reports/), then regenerate the pages.
# Usage: bash benchmarks/results.sh [WORK_DIR] [GROUP ...]
# groups: those of ALL below (default: all, in that order)
# Runs go to WORK_DIR (default runs/results); each group copies its --report JSON into docs/results/reports/GROUP/
# and `python scripts/results_pages.py` turns them into docs/results/*.md. Every command is seeded (seed 0).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-runs/results}; shift || true
ALL="embeddings continuous views goal partitions ogbench ogbench-more manipulation hrl ch7 invariant budgets"
GROUPS_=${*:-$ALL}
for g in $GROUPS_; do  # every group named is known before any runs (and before WORK_DIR or a reports folder is made)
  case " $ALL " in *" $g "*) ;; *) echo "unknown group $g (groups: $ALL)" >&2; exit 2 ;; esac
done

M=${MADREP:-madrep}
R=docs/results/reports
P=docs/results/plots  # the pages show these PNGs
mkdir -p "$W"
q=--quiet

keydoor_partition() {  # the compression function the KeyDoor agents use (Fig. 6.5): 1000 random walks in KeyDoor0, two regions
  $M collect --env madrep/KeyDoor0-v0 --policy random --episodes 1000 --format hdf5 --out "$W/keydoor0.hdf5" --overwrite $q
  $M train-compression "$W/keydoor0.hdf5" --regions 2 --w-h 0.2 --out "$W/comp-keydoor0" --overwrite $q
}

cube_gcsl() {  # NAME REPORT [train-gcsl options]: a GCSL policy on the cube-single data "$D" of "$id" and its 5 tasks x 50 episodes
  local name=$1 report=$2; shift 2
  $M train-gcsl "$D" "$@" --out "$W/cube-gcsl-$name" --overwrite $q
  $M eval gcsl "$W/cube-gcsl-$name" --env $id --report "$R/manipulation/${id%-v0}-$report.json" $q
}

maze_env() {  # MAZE (medium | large): the gymnasium-robotics id of the views group's maze
  if [ "$1" = large ]; then echo PointMaze_Large-v3; else echo PointMaze_Medium-v3; fi
}

lift29_run() {  # MAZE NAME [train-embedding options]: MAZE-lift-29-NAME-emb from the views group's 29-D data, scored at the cell centres
  local maze=$1 name=$2 env; env=$(maze_env "$1"); shift 2
  $M train-embedding "$W/views/$maze-lift-29.hdf5" "$@" --out "$W/views/$maze-lift-29-$name-emb" --overwrite $q
  $M eval mad "$W/views/$maze-lift-29-$name-emb" --env $env --env-kwargs '{"view": "lift-29"}' --report "$R/views/$maze-lift-29-$name.json"
}

ogbench_models() {  # ID DATA RUNS: OGBench's dataset of ID as pm-DATA.hdf5, then ogb-RUNS-emb and ogb-RUNS-dyn, every default
  $M collect --env $1 --policy ogbench --out "$W/pm-$2.hdf5" --overwrite $q
  $M train-embedding "$W/pm-$2.hdf5" --out "$W/ogb-$3-emb" --overwrite $q
  $M train-dynamics "$W/pm-$2.hdf5" --embedding "$W/ogb-$3-emb" --out "$W/ogb-$3-dyn" --overwrite $q
}

for g in $GROUPS_; do
  mkdir -p "$R/$g"
  case $g in
  embeddings)  # the six grid worlds: default objective, with jitter, and the thesis' ch. 8 objective
    python benchmarks/embedding_table.py --report "$R/embeddings/grid.json" ;;
  continuous)  # point-mass mazes (no observation repeats): Euclidean floor, stitching-graph reference, learned
    $M collect --env PointMaze_Medium-v3 --policy navigate --episodes 1000 --max-steps 200 --format hdf5 --out "$W/pm-medium.hdf5" --overwrite $q
    $M train-embedding "$W/pm-medium.hdf5" --out "$W/pm-medium-emb" --overwrite $q
    $M eval mad "$W/pm-medium-emb" --env PointMaze_Medium-v3 --dataset "$W/pm-medium.hdf5" --reference graph --report "$R/continuous/pm-medium-navigate.json"
    $M collect --env madrep/ContinuousOneWayMaze-v0 --policy random --episodes 1000 --max-steps 100 --format hdf5 --out "$W/oneway.hdf5" --overwrite $q
    $M train-embedding "$W/oneway.hdf5" --out "$W/oneway-emb" --overwrite $q
    $M eval mad "$W/oneway-emb" --env madrep/ContinuousOneWayMaze-v0 --dataset "$W/oneway.hdf5" --reference graph --report "$R/continuous/oneway.json"
    for w in Ring Serpentine; do  # thin one-way doors that refuse a move back: auto against today's other objectives
      f=door-$(echo $w | tr A-Z a-z)
      $M collect --env madrep/ContinuousDoor$w-v0 --policy random --episodes 1000 --max-steps 100 --format hdf5 --out "$W/$f.hdf5" --overwrite $q
      for obj in auto td-regression qrl; do
        $M train-embedding "$W/$f.hdf5" --objective $obj --out "$W/$f-$obj-emb" --overwrite $q
        $M eval mad "$W/$f-$obj-emb" --env madrep/ContinuousDoor$w-v0 --dataset "$W/$f.hdf5" --reference graph --report "$R/continuous/$f-$obj.json"
      done
    done ;;
  views)  # the same point-maze trajectories through views that are not the state (madrep.envs.views)
    for maze in medium large; do
      python benchmarks/bench_views.py --maze $maze --views xy,lift-29,lift-64,distract-6,pixels-64 --work "$W/views" --reports "$R/views"
    done
    python benchmarks/bench_views.py --maze medium --views lift-29 --episodes 5000 --tag 1m --work "$W/views" --reports "$R/views"
    K='{"view": "lift-29"}'
    $M train-embedding "$W/views/medium-lift-29.hdf5" --objective td-regression --out "$W/views/medium-lift-29-td-emb" --overwrite $q
    $M eval mad "$W/views/medium-lift-29-td-emb" --env PointMaze_Medium-v3 --env-kwargs "$K" --report "$R/views/medium-lift-29-td-regression.json"
    $M train-embedding "$W/views/medium-lift-29.hdf5" --objective stitch --stitch-nodes voxel --out "$W/views/medium-lift-29-voxel-emb" --overwrite $q
    $M eval mad "$W/views/medium-lift-29-voxel-emb" --env PointMaze_Medium-v3 --env-kwargs "$K" --report "$R/views/medium-lift-29-voxel.json"
    for maze in medium large; do lift29_run $maze one-unit --stitch-unit-neighbours 0; done  # landmarks in one unit, not local ones
    # the budget on landmark nodes: auto's 6000 steps against 3000 over three seeds, and other ways to spend it
    for s in 0 1 2; do lift29_run large steps-3000-seed$s --steps 3000 --seed $s; done
    lift29_run large seed1 --seed 1; lift29_run large seed2 --seed 2; lift29_run large steps-8000 --steps 8000
    lift29_run large steps-3000-batch-1024 --steps 3000 --batch-size 1024; lift29_run large steps-3000-hidden-256 --steps 3000 --hidden 256,256
    lift29_run large steps-3000-bins-8 --steps 3000 --input-bins 8; lift29_run large steps-3000-local-75 --steps 3000 --stitch-local 0.75
    lift29_run large local-75 --stitch-local 0.75; lift29_run medium steps-3000 --steps 3000; lift29_run medium local-75 --stitch-local 0.75
    B="$W/views/large-lift-29"  # the stitching graph's own distances beside the learned ones
    $M eval mad "$B-steps-3000-seed0-emb" --env PointMaze_Large-v3 --env-kwargs "$K" --reference graph --dataset "$B.hdf5" \
      --report "$R/views/large-lift-29-reference.json"
    for n in 500:n500 1000:n1k 2000:n2k 8000:n8k 16000:n16k; do  # the number of landmarks against the trend and the within part
      lift29_run medium "${n#*:}" --stitch-max-nodes "${n%%:*}"
    done
    for maze in medium large; do  # landmark edges measured in the fast step along their own direction
      python benchmarks/bench_views.py --maze $maze --views lift-29,lift-64,pixels-64 --tag directional --train-args=--stitch-directional \
        --work "$W/views" --reports "$R/views"
    done
    for maze in medium large; do  # the same runs against the ball's own geodesic beside cell BFS (eval mad prints both)
      E=$(maze_env $maze)
      for v in xy lift-29 lift-64 distract-6 pixels-64 lift-29-directional; do
        $M eval mad "$W/views/$maze-$v-emb" --env $E --env-kwargs "{\"view\": \"${v%-directional}\"}" --report "$R/views/geodesic/$maze-$v.json"
      done
    done
    python benchmarks/bench_fetchreach.py --episodes 100 300 1000 --work "$W/fetchreach" --report "$R/views/fetchreach.json"
    python benchmarks/bench_fetchreach.py --episodes 300 --train-args="--steps 6000" --tag steps-6000 --work "$W/fetchreach" \
      --report "$R/views/fetchreach-300-steps-6000.json"  # the budget of larger landmark data on this small one
    if [ -n "${MAD_PAPER_CODE:-}" ] && [ -n "${TORCHQMET:-}" ]; then  # the MAD paper's own code, given checkouts of it and of torchqmet
      for maze in medium large; do E=$(maze_env $maze)
        python benchmarks/bench_mad_paper.py --code "$MAD_PAPER_CODE" --torchqmet "$TORCHQMET" --data "$W/views/$maze-lift-29.hdf5" \
          --env $E --view lift-29 --budget 900 --report "$R/views/mad-paper-$maze-lift-29.json" &
      done; wait  # side by side, one core each
    fi
    # Plan-Dist through views on OGBench's pointmaze-medium-navigate: its 1000 x 1000 data seen through lift-29 and
    # through pixels-64 (12 GB of uint8 frames), the latent dynamics learned in the embedding's space
    for v in lift-29 pixels-64; do
      K="{\"view\": \"$v\"}"; d="$W/views/ogb-medium-$v"
      $M collect --env pointmaze-medium-navigate-v0 --policy ogbench --env-kwargs "$K" --out "$d.hdf5" --overwrite $q
      $M train-embedding "$d.hdf5" --out "$d-emb" --overwrite $q
      $M eval mad "$d-emb" --env pointmaze-medium-navigate-v0 --env-kwargs "$K" --report "$R/views/ogb-medium-$v-mad.json"
      $M train-dynamics "$d.hdf5" --embedding "$d-emb" --out "$d-dyn" --overwrite $q
      $M eval plan-dist --embedding "$d-emb" --dynamics "$d-dyn" --env pointmaze-medium-navigate-v0 --env-kwargs "$K" \
        --report "$R/views/ogb-medium-$v-plan-dist.json"
    done
    # GCSL on the same data: plain (x, y) and 29-D, and 29-D weighted by the MAD advantages of its embedding
    d="$W/views/ogb-medium"
    $M collect --env pointmaze-medium-navigate-v0 --policy ogbench --out "$d-xy.hdf5" --overwrite $q
    $M train-gcsl "$d-xy.hdf5" --out "$d-xy-gcsl" --overwrite $q
    $M eval gcsl "$d-xy-gcsl" --env pointmaze-medium-navigate-v0 --report "$R/views/ogb-medium-xy-gcsl.json"
    K='{"view": "lift-29"}'
    $M train-gcsl "$d-lift-29.hdf5" --out "$d-lift-29-gcsl" --overwrite $q
    $M eval gcsl "$d-lift-29-gcsl" --env pointmaze-medium-navigate-v0 --env-kwargs "$K" --report "$R/views/ogb-medium-lift-29-gcsl.json"
    $M train-gcsl "$d-lift-29.hdf5" --embedding "$d-lift-29-emb" --out "$d-lift-29-gcsl-mad" --overwrite $q
    $M eval gcsl "$d-lift-29-gcsl-mad" --env pointmaze-medium-navigate-v0 --env-kwargs "$K" --report "$R/views/ogb-medium-lift-29-gcsl-mad.json"
    # the same 29-D data with each landmark edge in the fast step along its own direction (--stitch-directional)
    $M train-embedding "$d-lift-29.hdf5" --stitch-directional --out "$d-lift-29-dir-emb" --overwrite $q
    $M eval mad "$d-lift-29-dir-emb" --env pointmaze-medium-navigate-v0 --env-kwargs "$K" --report "$R/views/ogb-medium-lift-29-directional-mad.json"
    $M train-dynamics "$d-lift-29.hdf5" --embedding "$d-lift-29-dir-emb" --out "$d-lift-29-dir-dyn" --overwrite $q
    $M eval plan-dist --embedding "$d-lift-29-dir-emb" --dynamics "$d-lift-29-dir-dyn" --env pointmaze-medium-navigate-v0 \
      --env-kwargs "$K" --report "$R/views/ogb-medium-lift-29-directional-plan-dist.json"
    $M train-gcsl "$d-lift-29.hdf5" --embedding "$d-lift-29-dir-emb" --out "$d-lift-29-dir-gcsl-mad" --overwrite $q
    $M eval gcsl "$d-lift-29-dir-gcsl-mad" --env pointmaze-medium-navigate-v0 --env-kwargs "$K" \
      --report "$R/views/ogb-medium-lift-29-directional-gcsl-mad.json"
    python benchmarks/bench_graph_units.py --work "$W/views" --report "$R/views/graph-units.json" \
      --views large-xy,medium-xy,large-lift-29,large-lift-64,large-pixels-64,medium-lift-29,medium-lift-64,medium-pixels-64,ogb-medium-xy,ogb-medium-lift-29
    # OGBench's data against the ball's own geodesic beside cell BFS: its (x, y) embedding and the 29-D one above
    $M train-embedding "$d-xy.hdf5" --out "$d-xy-emb" --overwrite $q
    $M eval mad "$d-xy-emb" --env pointmaze-medium-navigate-v0 --report "$R/views/geodesic/ogb-medium-xy.json"
    $M eval mad "$d-lift-29-emb" --env pointmaze-medium-navigate-v0 --env-kwargs "$K" --report "$R/views/geodesic/ogb-medium-lift-29.json"
    ;;
  goal)  # thesis Fig. 8.3, the 40x40 multi-goal GridWorld: Plan-Dist against GCSL and GCSL-TVP; MountainCar's two objectives
    $M collect --env madrep/GridWorld40-v0 --policy random --episodes 100 --format hdf5 --out "$W/grid40.hdf5" --overwrite $q
    $M train-embedding "$W/grid40.hdf5" --out "$W/grid40-emb" --overwrite $q
    $M train-dynamics "$W/grid40.hdf5" --embedding "$W/grid40-emb" --out "$W/grid40-dyn" --overwrite $q
    $M train-gcsl "$W/grid40.hdf5" --out "$W/grid40-gcsl" --overwrite $q
    $M train-gcsl "$W/grid40.hdf5" --tvp --out "$W/grid40-gcsl-tvp" --overwrite $q
    $M eval compare --env madrep/GridWorld40-v0 --dataset "$W/grid40.hdf5" --embedding "$W/grid40-emb" --dynamics "$W/grid40-dyn" \
      --gcsl "$W/grid40-gcsl" --gcsl-tvp "$W/grid40-gcsl-tvp" --episodes 100 --report "$R/goal/grid40.json"
    # MountainCar (thesis Table 8.1's DDQN data): auto's min-time embedding against the thesis' ch. 8 objective
    $M collect --env MountainCar-v0 --policy ddqn --episodes 100 --warmup-episodes 300 --seed 0 --format hdf5 --out "$W/mc.hdf5" --overwrite $q
    for o in auto thesis-ch8; do
      t=$([ $o = auto ] && echo "" || echo "-$o")
      $M train-embedding "$W/mc.hdf5" --objective $o --out "$W/mc-emb$t" --overwrite $q
      $M train-dynamics "$W/mc.hdf5" --embedding "$W/mc-emb$t" --out "$W/mc-dyn$t" --overwrite $q
      $M eval plan-dist --embedding "$W/mc-emb$t" --dynamics "$W/mc-dyn$t" --env MountainCar-v0 --episodes 20 --report "$R/goal/mountaincar$t-plan-dist.json"
      $M eval mad "$W/mc-emb$t" --env MountainCar-v0 --dataset "$W/mc.hdf5" --report "$R/goal/mountaincar$t-mad.json"
    done ;;
  partitions)  # thesis Figs 6.1, 6.2 (compression functions), 7.1 and 7.2 (MAD centroids, bottlenecks)
    $M collect --env madrep/NineRooms0-v0 --policy random --episodes 1000 --format hdf5 --out "$W/nine.hdf5" --overwrite $q
    $M train-compression "$W/nine.hdf5" --regions 9 --out "$W/comp-nine" --overwrite $q
    $M eval partition "$W/comp-nine" --env madrep/NineRooms0-v0 --report "$R/partitions/compression-nine.json" --plots "$P/compression-nine"
    keydoor_partition
    $M eval partition "$W/comp-keydoor0" --env madrep/KeyDoor0-v0 --report "$R/partitions/compression-keydoor0.json"
    $M collect --env madrep/FourRooms-v0 --env-kwargs '{"goal": null, "random_start": true}' --policy random --episodes 500 \
      --format hdf5 --out "$W/four.hdf5" --overwrite $q
    $M train-embedding "$W/four.hdf5" --out "$W/emb-four" --overwrite $q
    $M eval partition --embedding "$W/emb-four" --dataset "$W/four.hdf5" --distance-threshold 4 --env madrep/FourRooms-v0 \
      --env-kwargs '{"goal": null}' --report "$R/partitions/centroids-four.json" --plots "$P/centroids-four"
    $M eval bottleneck --embedding "$W/emb-four" --env madrep/FourRooms-v0 --env-kwargs '{"goal": null}' --report "$R/partitions/bottleneck-four.json" \
      --plots "$P/bottleneck-four" ;;
  ogbench)  # OGBench pointmaze-{medium,large}-navigate: regenerated data, learned MAD, Plan-Dist with the learned latent dynamics
    for maze in medium large; do
      id=pointmaze-$maze-navigate-v0
      ogbench_models $id $maze-navigate $maze
      [ $maze = medium ] && $M eval mad "$W/ogb-$maze-emb" --env $id --dataset "$W/pm-$maze-navigate.hdf5" --reference graph \
        --report "$R/ogbench/pointmaze-$maze-navigate-mad.json"
      $M eval plan-dist --embedding "$W/ogb-$maze-emb" --dynamics "$W/ogb-$maze-dyn" --env $id \
        --report "$R/ogbench/pointmaze-$maze-navigate-plan-dist.json"
      $M eval plan-dist --embedding "$W/ogb-$maze-emb" --dynamics "$W/ogb-$maze-dyn" --env $id --waypoints none \
        --n-sequences 256 --report "$R/ogbench/pointmaze-$maze-navigate-plan-dist-no-waypoints.json"  # the departure's effect
    done ;;
  ogbench-more)  # the giant maze's navigate data and every maze's stitch data, every default
    for id in pointmaze-giant-navigate-v0 pointmaze-{medium,large,giant}-stitch-v0; do
      n=${id#pointmaze-}; n=${n%-v0}
      ogbench_models $id $n $n
      $M eval plan-dist --embedding "$W/ogb-$n-emb" --dynamics "$W/ogb-$n-dyn" --env $id --report "$R/ogbench/pointmaze-$n-plan-dist.json"
    done ;;
  manipulation)  # OGBench cube-single-play from a tenth of its data (100 episodes): Plan-Dist and GCSL from the learned MAD
    id=cube-single-play-v0; D="$W/cube-single-play-100.hdf5"
    $M collect --env $id --policy ogbench --episodes 100 --out "$D" --overwrite $q
    $M train-embedding "$D" --steps 3000 --out "$W/cube-emb" --overwrite $q  # the saved rows' budget (auto: 6000 on landmark nodes)
    $M train-dynamics "$D" --embedding "$W/cube-emb" --out "$W/cube-dyn" --overwrite $q
    $M eval plan-dist --embedding "$W/cube-emb" --dynamics "$W/cube-dyn" --env $id --report "$R/manipulation/cube-single-play-plan-dist.json" $q
    cube_gcsl mad gcsl-mad --embedding "$W/cube-emb"
    $M train-embedding "$D" --objective td-regression --out "$W/cube-emb-td" --overwrite $q
    cube_gcsl mad-td gcsl-mad-td --embedding "$W/cube-emb-td"
    python benchmarks/distance_along.py "$W/cube-emb-td" "$D" --swap 19:28 --report "$R/manipulation/cube-single-play-td-distance-along.json"
    cube_gcsl mad-td-s1 gcsl-mad-td-policy-seed1 --embedding "$W/cube-emb-td" --seed 1  # a second seed: the policy's
    $M train-embedding "$D" --objective td-regression --seed 1 --out "$W/cube-emb-td-s1" --overwrite $q  # and both
    cube_gcsl mad-td-all-s1 gcsl-mad-td-seed1 --embedding "$W/cube-emb-td-s1" --seed 1
    cube_gcsl h25 gcsl-h25 --horizon 25
    python benchmarks/distance_along.py "$W/cube-emb" "$D" --swap 19:28 --report "$R/manipulation/cube-single-play-distance-along.json"
    id=cube-single-noisy-v0; D="$W/cube-single-noisy-100.hdf5"  # the noisy oracle's data, the same agent
    $M collect --env $id --policy ogbench --episodes 100 --out "$D" --overwrite $q
    $M train-embedding "$D" --objective td-regression --out "$W/cube-noisy-emb-td" --overwrite $q
    cube_gcsl noisy-mad-td gcsl-mad-td --embedding "$W/cube-noisy-emb-td"
    python benchmarks/bench_agent_step.py --report "$R/manipulation/agent-step.json" ;;  # what the published agents cost here
  hrl)  # thesis Fig. 6.5: HRL (a learned compression function's regions) against DDQN-PER on KeyDoor, 5 seeds
    keydoor_partition
    for s in 0 1 2 3 4; do  # madrep's defaults, then the thesis' settings (--preset thesis: Tables 6.1, 6.2)
      $M train-agent --agent hrl --env KeyDoor-v0 --partition "$W/comp-keydoor0" --steps 6000 --seed $s --out "$W/kd-hrl-$s" --overwrite $q >/dev/null
      $M train-agent --agent ddqn-per --env KeyDoor-v0 --steps 6000 --seed $s --out "$W/kd-ddqn-$s" --overwrite $q >/dev/null
      $M train-agent --agent hrl --preset thesis --env KeyDoor-v0 --partition "$W/comp-keydoor0" --steps 6000 --seed $s \
        --out "$W/kd-thesis-hrl-$s" --overwrite $q >/dev/null
      $M train-agent --agent ddqn-per --preset thesis --env KeyDoor-v0 --steps 6000 --seed $s --out "$W/kd-thesis-ddqn-$s" --overwrite $q >/dev/null
    done
    $M eval agents "$W"/kd-hrl-? "$W"/kd-ddqn-? --report "$R/hrl/keydoor.json" --plots "$P/hrl-keydoor"
    $M eval agents "$W"/kd-thesis-hrl-? "$W"/kd-thesis-ddqn-? --report "$R/hrl/keydoor-thesis.json" --plots "$P/hrl-keydoor-thesis" ;;
  ch7)  # thesis Figs 7.4, 7.5: Skill-SMDP (online MAD centroids, Alg. 7.1) against flat Q-learning, 5 seeds
    for s in 0 1 2 3 4; do
      $M train-agent --agent skill-smdp --env EmptyGridWorld-v0 --steps 80000 --refine farthest --option-updates 100 --seed $s \
        --out "$W/empty-skill-$s" --overwrite $q >/dev/null
      $M train-agent --agent q --env EmptyGridWorld-v0 --steps 80000 --seed $s --out "$W/empty-flat-$s" --overwrite $q >/dev/null
    done
    $M eval agents "$W"/empty-skill-? "$W"/empty-flat-? --report "$R/ch7/empty.json" --plots "$P/ch7-empty"
    for s in 0 1 2 3 4; do  # Fig. 7.5: the same on KeyDoorGridWorld
      $M train-agent --agent skill-smdp --env KeyDoorGridWorld-v0 --steps 30000 --seed $s --out "$W/kdgw-skill-$s" --overwrite $q >/dev/null
      $M train-agent --agent q --env KeyDoorGridWorld-v0 --steps 30000 --seed $s --out "$W/kdgw-flat-$s" --overwrite $q >/dev/null
    done
    $M eval agents "$W"/kdgw-skill-? "$W"/kdgw-flat-? --report "$R/ch7/keydoor-grid.json" --plots "$P/ch7-keydoor-grid" ;;
  invariant)  # thesis Fig. 5.3: InvariantHRL against SIL and SIL-EXP on KeyDoorTreasure1 with sparse rewards, 5 seeds
    for s in 0 1 2 3 4; do
      for a in invariant-hrl sil sil-exp; do
        $M train-agent --agent $a --env KeyDoorTreasure1-v0 --env-kwargs '{"sparse": true}' --steps 20000 --seed $s \
          --out "$W/kdt1-sparse-$a-$s" --overwrite $q >/dev/null
      done
      $M train-agent --agent invariant-hrl --preset thesis --env KeyDoorTreasure1-v0 --env-kwargs '{"sparse": true}' --steps 20000 \
        --seed $s --out "$W/kdt1-sparse-thesis-invariant-hrl-$s" --overwrite $q >/dev/null
    done
    $M eval agents "$W"/kdt1-sparse-invariant-hrl-? "$W"/kdt1-sparse-sil-? "$W"/kdt1-sparse-sil-exp-? --window 20 \
      --report "$R/invariant/kdt1-sparse.json" --plots "$P/invariant-kdt1-sparse"
    $M eval agents "$W"/kdt1-sparse-thesis-invariant-hrl-? --window 20 --report "$R/invariant/kdt1-sparse-thesis.json" ;;
  budgets)  # the thesis' own budgets where madrep's defaults run less: Fig. 6.5 at 10^5 env steps with the thesis' settings,
    # and the thesis' ch. 8 objective at its 10^5 gradient steps on CorridorMaze, where it scores lowest at 3000
    [ -f "$W/comp-keydoor0/summary.json" ] || keydoor_partition
    for s in 0 1 2 3 4; do
      $M train-agent --agent hrl --preset thesis --env KeyDoor-v0 --partition "$W/comp-keydoor0" --steps 100000 --seed $s \
        --out "$W/kd100k-thesis-hrl-$s" --overwrite $q >/dev/null
      $M train-agent --agent ddqn-per --preset thesis --env KeyDoor-v0 --steps 100000 --seed $s --out "$W/kd100k-thesis-ddqn-$s" --overwrite $q >/dev/null
    done
    $M eval agents "$W"/kd100k-thesis-hrl-? "$W"/kd100k-thesis-ddqn-? --report "$R/budgets/keydoor-100k-thesis.json" --plots "$P/budgets-keydoor"
    python benchmarks/embedding_table.py --worlds CorridorMaze-v0 --columns td-regression --steps 100000 \
      --report "$R/budgets/grid-100k.json" ;;
  esac
done
python scripts/results_pages.py --work-dir "$W"   # paths under WORK_DIR in the reports, then the pages
