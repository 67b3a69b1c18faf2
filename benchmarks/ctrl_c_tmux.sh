#!/usr/bin/env bash
# Ctrl-C in a real terminal: tmux `send-keys C-c` on train-agent and on train-embedding, each running in a tmux
# pane (a TTY: progress bar on, SIGINT to the foreground process group, as a person pressing Ctrl-C).
#
#   bash benchmarks/ctrl_c_tmux.sh [WORKDIR]        # default WORKDIR: ${TMPDIR:-/tmp}/madrep-ctrl-c
#
# For each command it checks: exit status 130, the pane's one line `madrep: stopped at step N of M; continue
# with --resume`, that the same command with --resume completes, and that its final files (curve.csv;
# model.safetensors) equal an uninterrupted run's byte for byte. Prints one line per check and exits 1 on a failure.
# Needs tmux (`which tmux`); $PYTHON (default python3) with madrep's dependencies. About a minute on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v tmux >/dev/null; then
    echo "ctrl_c_tmux: tmux is not installed (apt-get install tmux); nothing checked" >&2
    exit 1
fi
PY=${PYTHON:-python3}
WORK=${1:-${TMPDIR:-/tmp}/madrep-ctrl-c}
rm -rf "$WORK" && mkdir -p "$WORK"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" MPLBACKEND=Agg
SESSION="madrep-ctrl-c-$$"
FAIL=0
check() { if eval "$2"; then echo "ok:   $1"; else echo "FAIL: $1"; FAIL=1; fi; }
trap 'tmux kill-session -t "$SESSION" 2>/dev/null || true' EXIT

# run_stopped NAME WAIT_FILE DELAY ARGS...: the command in a tmux pane, Ctrl-C DELAY seconds after WAIT_FILE appears
run_stopped() {
    local name=$1 wait_file=$2 delay=$3; shift 3
    local cmd="$PY -m madrep $* ; echo \$? > $WORK/$name.rc"
    tmux new-session -d -s "$SESSION" -x 220 -y 40 "cd $PWD && $cmd; sleep 600"
    for _ in $(seq 600); do [ -e "$wait_file" ] && break; sleep 0.1; done
    sleep "$delay"
    tmux send-keys -t "$SESSION" C-c
    for _ in $(seq 600); do [ -e "$WORK/$name.rc" ] && break; sleep 0.1; done
    tmux capture-pane -p -t "$SESSION" -S -200 > "$WORK/$name.pane"
    tmux kill-session -t "$SESSION"
}

sha() { sha256sum "$1" | cut -d' ' -f1; }

# ---- train-agent (ddqn-per: networks, optimiser, prioritized replay)
AGENT=(train-agent --agent ddqn-per --env NineRooms1-v0 --steps 3000 --seed 0 --threads 1)
"$PY" -m madrep "${AGENT[@]}" --out "$WORK/agent-full" > /dev/null
run_stopped agent "$WORK/agent/config.json" 3 "${AGENT[@]}" --out "$WORK/agent"  # (a Ctrl-C during set-up: 'madrep: interrupted')
check "train-agent: Ctrl-C exits 130 (got $(cat "$WORK/agent.rc" 2>/dev/null))" '[ "$(cat "$WORK/agent.rc" 2>/dev/null)" = 130 ]'
LINE=$(grep -oE 'madrep: stopped at step [0-9]+ of 3000; continue with --resume$' "$WORK/agent.pane" || true)  # after the pane's echoed ^C
check "train-agent: one line '${LINE:-<missing>}'" '[ -n "$LINE" ]'
check "train-agent: checkpoint.pt written, no summary.json" '[ -e "$WORK/agent/checkpoint.pt" ] && [ ! -e "$WORK/agent/summary.json" ]'
"$PY" -m madrep "${AGENT[@]}" --out "$WORK/agent" --resume > /dev/null
check "train-agent --resume completes" '[ -e "$WORK/agent/summary.json" ]'
check "train-agent: curve.csv and option_graph.json equal the uninterrupted run's" \
    '[ "$(sha "$WORK/agent/curve.csv")" = "$(sha "$WORK/agent-full/curve.csv")" ] && cmp -s "$WORK/agent/option_graph.json" "$WORK/agent-full/option_graph.json"'

# ---- train-embedding (weights, optimiser, schedule, sampler streams)
"$PY" -m madrep collect --env madrep/NineRooms0-v0 --episodes 50 --seed 0 --out "$WORK/walks.hdf5" --quiet > /dev/null
EMB=(train-embedding "$WORK/walks.hdf5" --steps 2000 --eval-every 250 --seed 0 --threads 1)
"$PY" -m madrep "${EMB[@]}" --out "$WORK/emb-full" --quiet > /dev/null
run_stopped emb "$WORK/emb/metrics.csv" 1 "${EMB[@]}" --out "$WORK/emb"  # in the loop: its first metric row is written
check "train-embedding: Ctrl-C exits 130 (got $(cat "$WORK/emb.rc" 2>/dev/null))" '[ "$(cat "$WORK/emb.rc" 2>/dev/null)" = 130 ]'
LINE=$(grep -oE 'madrep: stopped at step [0-9]+ of 2000; continue with --resume$' "$WORK/emb.pane" || true)
check "train-embedding: one line '${LINE:-<missing>}'" '[ -n "$LINE" ]'
"$PY" -m madrep "${EMB[@]}" --out "$WORK/emb" --resume --quiet > /dev/null
check "train-embedding --resume completes" '[ -e "$WORK/emb/summary.json" ]'
check "train-embedding: model.safetensors equals the uninterrupted run's" \
    '[ "$(sha "$WORK/emb/model.safetensors")" = "$(sha "$WORK/emb-full/model.safetensors")" ]'
exit $FAIL
