#!/usr/bin/env bash
# The libfranka client (`ergocap cobot run`) against franka-sim, a simulated robot server
# speaking the real Franka (FCI) protocol. franka-sim pins numpy 1.26 and mujoco < 3.3, so
# it gets a venv of its own, built from PyPI; its Panda model is example-robot-data's,
# written by src/ergocap/robot/mjcf.py run with that venv's python. The server listens on
# all addresses: server and client run inside one loopback-only network namespace.
#
#   benchmarks/cobot_franka_sim.sh setup DIR          # venv + MJCF (~40 s; idempotent)
#   benchmarks/cobot_franka_sim.sh run DIR [ARGS…]    # server + `ergocap cobot run --json ARGS…` in a netns
#
# ERGOCAP: the ergocap command (default: .venv/bin/ergocap of this repo). Needs root or
# user namespaces for `unshare -n`. Prints the client's JSON report on stdout.
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
cmd=${1:?usage: cobot_franka_sim.sh setup|run DIR [ARGS]}; dir=${2:?usage: cobot_franka_sim.sh setup|run DIR [ARGS]}
shift 2
case "$cmd" in
setup)
  if [ ! -x "$dir/venv/bin/run-franka-sim-server" ]; then
    python3 -m venv "$dir/venv"
    "$dir/venv/bin/pip" install -q "franka-sim==1.1.7" "example-robot-data==6.0.0"
  fi
  [ -f "$dir/panda_mjcf/panda.xml" ] || "$dir/venv/bin/python" "$here/src/ergocap/robot/mjcf.py" "$dir/panda_mjcf" --keep-fingers >&2
  ;;
run)
  [ -f "$dir/panda_mjcf/panda.xml" ] || { echo "run first: $0 setup $dir" >&2; exit 2; }
  ergocap=${ERGOCAP:-$here/.venv/bin/ergocap}
  unshare -n bash -s -- "$dir" "$ergocap" "$@" <<'NETNS'
set -euo pipefail
dir=$1; ergocap=$2; shift 2
ip link set lo up
FR3_MJCF="$dir/panda_mjcf/panda.xml" "$dir/venv/bin/run-franka-sim-server" --no-gripper ${FRANKA_SIM_FLAGS:-} > "$dir/server.log" 2>&1 &
pid=$!
trap 'kill $pid 2>/dev/null; wait $pid 2>/dev/null || true' EXIT
for _ in $(seq 1 150); do (exec 3<>/dev/tcp/127.0.0.1/1337) 2>/dev/null && break; sleep 0.2; done
(exec 3<>/dev/tcp/127.0.0.1/1337) 2>/dev/null || { echo "franka-sim did not open 127.0.0.1:1337 (see $dir/server.log)" >&2; exit 1; }
"$ergocap" cobot run --robot 127.0.0.1 --json "$@"
NETNS
  ;;
*) echo "usage: cobot_franka_sim.sh setup|run DIR [ARGS]" >&2; exit 2 ;;
esac
