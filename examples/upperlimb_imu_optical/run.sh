#!/usr/bin/env bash
# The main job on bundled real data: calibrate the 4-IMU right arm from the N-pose and the
# functional trials, then compute the drinking trial's joint angles, positions and a plot.
#   bash examples/upperlimb_imu_optical/run.sh [OUT_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-out/upperlimb}
mkdir -p "$out"
t="$here/trials"
ergocap calibrate-body "$here/suit.toml" \
  --static npose="$t/01_N_cali:0-1" \
  --functional elbow_flexion="$t/02_eFlexCali" \
  --functional elbow_pronation="$t/03_eProCali" \
  --functional wrist_flexion="$t/04_wFlexCali" \
  --functional wrist_deviation="$t/05_wDevCali" \
  --heading-trial "$t/09_sEleCali" --heading-trial "$t/10_sProCali" \
  -o "$out/calibration.json"
ergocap kinematics "$t/18_drinking" --suit "$here/suit.toml" --calibration "$out/calibration.json" \
  -o "$out/drinking_angles.csv" --positions "$out/drinking_positions.csv" \
  --mot "$out/drinking.mot" --bvh "$out/drinking.bvh" --plot "$out/drinking_angles.png"
echo "wrote $out/calibration.json, $out/drinking_angles.csv and $out/drinking_angles.png"
# Ergonomic assessment of the drinking trial against an illustrative task description:
# OCRA index (posture measured from the angles), checklist, RULA and REBA, as one HTML page.
ergocap assess "$t/18_drinking" --suit "$here/suit.toml" --calibration "$out/calibration.json" \
  --task "$here/drinking_task.toml" -o "$out/drinking_report.html" --json "$out/drinking_summary.json"
echo "wrote $out/drinking_report.html and $out/drinking_summary.json"
