"""The Panda of example-robot-data as a MuJoCo model (offline: no menagerie download).

MuJoCo reads the URDF once its ``package://`` mesh paths point at the collision STLs
copied next to the output and a ``<mujoco><compiler …/>`` block is added; visuals are
dropped, inertias balanced, contacts switched off (neighbouring links' primitives
overlap and would lock joint 1), and a little joint damping stands for the real joints'
friction.

This file imports only the standard library and ``mujoco`` so that another environment
(the franka-sim peer's, which pins mujoco < 3.3 and numpy 1.26) can run it as a script:

    python mjcf.py OUT_DIR [--description DIR] [--keep-fingers] [--motors]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import sysconfig
from pathlib import Path
from typing import Any

__all__ = ["panda_spec", "write_panda_mjcf", "description_dir"]

_REL = os.path.join("cmeel.prefix", "share", "example-robot-data", "robots", "panda_description")
#: Franka's joint torque limits (N·m): joints 1-4 and 5-7.
EFFORT_NM = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


def description_dir() -> Path:
    """The installed ``panda_description`` folder of example-robot-data."""
    for r in [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]] + sys.path:
        d = Path(r) / _REL
        if (d / "urdf" / "panda.urdf").is_file():
            return d
    raise FileNotFoundError(f"example-robot-data is not installed: no {_REL}/urdf/panda.urdf")


def panda_spec(mesh_dir: str | os.PathLike[str], description: str | os.PathLike[str] | None = None,
               lock_fingers: bool = True, motors: bool = True, joint_damping: float = 0.5) -> Any:
    """A ``mujoco.MjSpec`` of the Panda; copies the collision meshes into ``mesh_dir``.

    Parameters
    ----------
    mesh_dir : path
        Folder the STL files are copied to (the model refers to it).
    description : path, optional
        The ``panda_description`` folder (default: the installed example-robot-data).
    lock_fingers : bool
        Turn the two finger joints into fixed joints (nq = 7, as the pinocchio model).
    motors : bool
        Add one torque motor per arm joint, limited to Franka's joint torques.
    joint_damping : float
        Viscous damping of the arm joints (N·m·s/rad).
    """
    import mujoco

    root = Path(description) if description is not None else description_dir()
    out = Path(mesh_dir)
    out.mkdir(parents=True, exist_ok=True)
    for f in os.listdir(root / "meshes" / "collision"):
        shutil.copy(root / "meshes" / "collision" / f, out / f)
    urdf = (root / "urdf" / "panda.urdf").read_text()
    urdf = re.sub(r"package://example-robot-data/robots/panda_description/meshes/(visual|collision)/(\w+)\.(dae|stl)",
                  r"\2.stl", urdf)
    if lock_fingers:
        urdf = re.sub(r'(<joint name="panda_finger_joint\d" type=")prismatic(")', r"\1fixed\2", urdf)
    compiler = (f'\n<mujoco><compiler meshdir="{out.resolve()}" discardvisual="true" balanceinertia="true" '
                'fusestatic="false"/></mujoco>')
    urdf = re.sub(r"(<robot[^>]*>)", lambda m: m.group(1) + compiler, urdf, count=1)
    spec = mujoco.MjSpec.from_string(urdf)
    for g in spec.geoms:
        g.contype = 0
        g.conaffinity = 0
    for j in spec.joints:
        d = 0.0 if "finger" in j.name else joint_damping
        try:
            j.damping = d
        except TypeError:  # mujoco 4 takes (linear, quadratic, cubic) damping coefficients
            j.damping = [d, 0.0, 0.0]
    if motors:
        for i in range(7):
            a = spec.add_actuator()
            a.name = f"motor{i + 1}"
            a.target = f"panda_joint{i + 1}"
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.ctrllimited = True
            a.ctrlrange = [-EFFORT_NM[i], EFFORT_NM[i]]
    return spec


def write_panda_mjcf(out_dir: str | os.PathLike[str], **kw: Any) -> Path:
    """Write ``panda.xml`` (and its meshes) into ``out_dir``; returns the XML path."""
    spec = panda_spec(out_dir, **kw)
    spec.compile()
    path = Path(out_dir) / "panda.xml"
    path.write_text(spec.to_xml())
    return path


def _main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Write the Panda of example-robot-data as MuJoCo XML.")
    ap.add_argument("out_dir")
    ap.add_argument("--description", default=None, help="panda_description folder (default: installed)")
    ap.add_argument("--keep-fingers", action="store_true", help="keep the finger joints (franka-sim expects nq=9)")
    ap.add_argument("--motors", action="store_true", help="add 7 torque motors")
    a = ap.parse_args(argv)
    p = write_panda_mjcf(a.out_dir, description=a.description, lock_fingers=not a.keep_fingers, motors=a.motors)
    print(f"MJCF written to {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
