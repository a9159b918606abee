#!/usr/bin/env bash
# Joint moments of the drinking trial with a simulated 0.3 kg cup in the right hand
# (cup_wrench.csv, 50 Hz, sensor pose cup_pose.toml; see make_cup_wrench.py), after run.sh:
#   bash examples/upperlimb_imu_optical/loads.sh [OUT_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-out/upperlimb}
[ -f "$out/calibration.json" ] || bash "$here/run.sh" "$out"
ergocap loads "$here/trials/18_drinking" --suit "$here/suit.toml" --calibration "$out/calibration.json" \
  --wrench "$here/cup_wrench.csv" --ft-pose "$here/cup_pose.toml" --mass-kg 75 \
  -o "$out/drinking_torques.csv" --forces "$out/drinking_joint_forces.csv"
ergocap limits --height-m 1.75
echo "wrote $out/drinking_torques.csv"
