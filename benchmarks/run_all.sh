#!/usr/bin/env bash
# Run every benchmark and the walking validation on a clean snapshot of a commit.
#
#   benchmarks/run_all.sh [COMMIT=HEAD] [OUT_DIR=/tmp/ergocap_bench]
#
# The snapshot (git archive) keeps work in progress in the working tree out of the
# figures; each JSON result names the commit it measured ("machine.ergocap.commit").
# Benchmarks run one after the other (never in parallel: they share the CPUs).
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
COMMIT="${1:-HEAD}"
OUT="${2:-/tmp/ergocap_bench}"
PY="${PYTHON:-python}"
SNAP="$(mktemp -d /tmp/ergocap_snap.XXXXXX)"
trap 'rm -rf "$SNAP"' EXIT
git -C "$REPO" archive "$COMMIT" | tar -x -C "$SNAP"
git -C "$REPO" rev-parse --short "$COMMIT" > "$SNAP/COMMIT"
export ERGOCAP_SHARED="${ERGOCAP_SHARED:-$REPO/../shared}"
export PYTHONPATH="$SNAP/src${PYTHONPATH:+:$PYTHONPATH}"
mkdir -p "$OUT"
cd "$SNAP"
"$PY" -c "import ergocap, sys; assert ergocap.__file__.startswith('$SNAP'), ergocap.__file__"
echo "commit $(cat "$SNAP/COMMIT"), results in $OUT" >&2
"$PY" benchmarks/kinematics_vs_opensense.py --peer-repeat 3 > "$OUT/kinematics_vs_opensense.json"
"$PY" benchmarks/shift_8h.py > "$OUT/shift_8h.json"
"$PY" benchmarks/live_step_latency.py > "$OUT/live_step_latency.json"
"$PY" benchmarks/validate_walking.py > "$OUT/validate_walking.txt" || true
tail -n 1 "$OUT"/*.json "$OUT/validate_walking.txt" | cut -c1-400
