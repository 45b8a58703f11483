#!/usr/bin/env bash
# Load check: the tests that run in real time (the hardware loop against the emulator, the bus,
# cameras and kinematics on it, the tension loop, scale-out and process-worker training) with
# one core held busy, as on a loaded 2-core machine. Runs them REPEATS times (default 3), stops
# at the first failing round, and prints one line per round and a summary.
#
#   bench/load_check.sh [REPEATS]        or: make load-check [REPEATS=3]
#
# Exit status: 0 if every round passed, else pytest's status of the failing round (its log is
# kept and named). The busy process is killed on any exit (trap), Ctrl-C included.
set -u
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
REPEATS=${1:-3}
case $REPEATS in '' | *[!0-9]* | 0) echo "usage: $0 [REPEATS >= 1], got '$REPEATS'" >&2; exit 2 ;; esac
TESTS=(tests/hardware tests/tdcr_twin/control/test_inner.py tests/sim2real/test_kinematics.py tests/training/test_scale_out.py
       tests/training/test_train_ddpg.py)

"$PY" -c 'while True: pass' &
BUSY=$!
LOG=$(mktemp -t load_check.XXXXXX)
cleanup() { kill "$BUSY" 2>/dev/null; wait "$BUSY" 2>/dev/null; }
trap cleanup EXIT
trap 'exit 130' INT TERM
echo "load-check: ${#TESTS[@]} test paths, $REPEATS round(s), one core busy (pid $BUSY), $(nproc) cores"
t_all=$(date +%s)
for round in $(seq 1 "$REPEATS"); do
    t0=$(date +%s)
    "$PY" -m pytest -q -p no:cacheprovider "${TESTS[@]}" > "$LOG" 2>&1
    status=$?
    # pytest's last line: "N passed[, M failed][, W warnings] in T s (H:MM:SS)"
    # the load average shows what else the machine ran (this check alone: about 2)
    echo "round $round/$REPEATS: $(tail -n 1 "$LOG" | tr -d '=' | sed 's/^ *//; s/ *$//') (wall $(( $(date +%s) - t0 )) s," \
         "load average $(cut -d' ' -f1-3 /proc/loadavg))"
    if [ "$status" -ne 0 ]; then
        grep -E '^(FAILED|ERROR) ' "$LOG"
        echo "load-check: FAILED in round $round of $REPEATS after $(( $(date +%s) - t_all )) s; log: $LOG"
        exit "$status"
    fi
done
rm -f "$LOG"
echo "load-check: passed $REPEATS of $REPEATS rounds in $(( $(date +%s) - t_all )) s"
