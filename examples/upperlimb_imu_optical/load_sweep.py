"""The force multiplier of the drinking trial against the load in the hand (docs/ergonomics.md).

The bundled cup wrench (0.3 kg) scaled to heavier loads, through ``Pipeline.assess`` with
both readings of the joint torques (``force_from_torques``): the external-wrench part
(the default) and the whole moment (thesis 3.4.4). Prints a Markdown table.

    python examples/upperlimb_imu_optical/load_sweep.py
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ergocap.loads import read_wrench_csv
from ergocap.loads.wrench import WrenchSeries
from ergocap.pipeline import Pipeline

HERE = Path(__file__).resolve().parent
T = HERE / "trials"


def main() -> None:
    p = Pipeline.from_files(HERE / "suit.toml", task=HERE / "drinking_task.toml", ft_pose=HERE / "cup_pose.toml")
    p.calibrate({"npose": (T / "01_N_cali", (0.0, 1.0))},
                {"elbow_flexion": T / "02_eFlexCali", "elbow_pronation": T / "03_eProCali",
                 "wrist_flexion": T / "04_wFlexCali", "wrist_deviation": T / "05_wDevCali"})
    rec = p.read(T / "18_drinking")
    cup = read_wrench_csv(HERE / "cup_wrench.csv")
    base = p.assess(rec).ocra["right"]
    total = replace(p, task=replace(p.task, force_from_torques="total"))
    print(f"Without a wrench (Borg 1 from the task file): FoM {base.multipliers['force_multiplier']:.2f}, "
          f"OCRA {base.ocra_index:.2f}\n")
    print("| load in the hand | mean %MVC (external) | FoM | OCRA | mean %MVC (total) | FoM | OCRA | "
          "peak shoulder flexion moment: external / own weight+motion (N·m) |")
    print("|---|---|---|---|---|---|---|---|")
    for kg in (0.3, 1.0, 2.0, 3.0, 5.0):
        ws = WrenchSeries(cup.time_s, cup.wrench * (kg / 0.3))
        a, b = p.assess(rec, ws), total.assess(rec, ws)
        ra, rb = a.ocra["right"], b.ocra["right"]
        ax = a.summary()["torques"]["axes"]["right_shoulder_flexion"]
        print(f"| {kg:g} kg | {a.summary()['torques']['mean_mvc_pct']['right']:.1f} | "
              f"{ra.multipliers['force_multiplier']:.2f} | {ra.ocra_index:.2f} | "
              f"{b.summary()['torques']['mean_mvc_pct']['right']:.1f} | {rb.multipliers['force_multiplier']:.2f} | "
              f"{rb.ocra_index:.2f} | {ax['external']['peak_abs_Nm']:.2f} / {ax['body']['peak_abs_Nm']:.2f} |")


if __name__ == "__main__":
    main()
