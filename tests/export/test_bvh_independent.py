"""ergocap's BVH read by an independent parser from PyPI (bvhio): the skeleton it rebuilds from the
file is the one ergocap computed (Eq. 16 joint positions), frame by frame."""

from __future__ import annotations

import warnings

import numpy as np

with warnings.catch_warnings():  # bvhio imports PyGLM the way PyGLM now deprecates
    warnings.simplefilter("ignore", PendingDeprecationWarning)
    import bvhio  # the `dev` extra

from ergocap.export import Take, export_take


def test_bvhio_rebuilds_ergocap_joint_positions(upper_limb, tmp_path):
    p, res = upper_limb
    path = tmp_path / "drinking.bvh"
    export_take(Take.from_result(res, p.body), bvh=path)
    root = bvhio.readAsHierarchy(str(path))
    joints = {j.Name: j for j, _, _ in root.layout()}
    assert list(joints) == ["chest", "right_upper_arm", "right_forearm", "right_hand"]
    bvh = bvhio.readAsBvh(str(path))
    assert bvh.FrameCount == res.time_s.size
    assert abs(bvh.FrameTime - (res.time_s[-1] - res.time_s[0]) / (res.time_s.size - 1)) < 1e-9
    points = {"right_upper_arm": "right_shoulder", "right_forearm": "right_elbow", "right_hand": "right_wrist"}
    idx = {n: res.point_names.index(n) for n in points.values()}
    worst = 0.0
    for f in range(0, res.time_s.size, 150):
        root.loadPose(f)
        for seg, point in points.items():
            pos = np.array(joints[seg].PositionWorld) / 100.0  # the file is in centimetres
            worst = max(worst, float(np.max(np.abs(pos - res.positions_m[f, idx[point]]))))
    assert worst < 1e-6  # metres: the file's 10 significant digits
