"""The .osim reader and its forward kinematics: against an analytic model, and against OpenSim 4.6 itself."""

from __future__ import annotations

import numpy as np
import opensim as osim  # the `peer` extra: CI installs it (.ci/run)
import pytest

from ergocap.errors import InputError
from ergocap.export import read_osim
from ergocap.export.osim_functions import parse_function
from ergocap.export.osim_model import xyz_body_fixed

osim.Logger.setLevelString("Error")

# A two-segment leg written by hand: a free pelvis, a ZXY hip (mirrored-style -1 slope on
# adduction), a pin knee with a spline-coupled translation, a weld, and a coupler.
TINY = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="tiny_leg">
  <BodySet><objects>
    <Body name="pelvis"><mass>10</mass></Body>
    <Body name="thigh"><mass>5</mass></Body>
    <Body name="shank"><mass>3</mass></Body>
    <Body name="marker_plate"><mass>0.1</mass></Body>
  </objects></BodySet>
  <JointSet><objects>
    <CustomJoint name="root">
      <socket_parent_frame>ground_offset</socket_parent_frame>
      <socket_child_frame>pelvis_offset</socket_child_frame>
      <coordinates>
        <Coordinate name="tilt"><default_value>0</default_value><range>-3 3</range></Coordinate>
        <Coordinate name="ty"><default_value>1.0</default_value><range>-1 2</range></Coordinate>
      </coordinates>
      <frames>
        <PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent>
          <translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="pelvis_offset"><socket_parent>/bodyset/pelvis</socket_parent>
          <translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      </frames>
      <SpatialTransform>
        <TransformAxis name="rotation1"><coordinates>tilt</coordinates><axis>0 0 1</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction></TransformAxis>
        <TransformAxis name="rotation2"><coordinates></coordinates><axis>1 0 0</axis>
          <Constant name="function"><value>0</value></Constant></TransformAxis>
        <TransformAxis name="rotation3"><coordinates></coordinates><axis>0 1 0</axis>
          <Constant name="function"><value>0</value></Constant></TransformAxis>
        <TransformAxis name="translation1"><coordinates></coordinates><axis>1 0 0</axis>
          <Constant name="function"><value>0</value></Constant></TransformAxis>
        <TransformAxis name="translation2"><coordinates>ty</coordinates><axis>0 1 0</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction></TransformAxis>
        <TransformAxis name="translation3"><coordinates></coordinates><axis>0 0 1</axis>
          <Constant name="function"><value>0</value></Constant></TransformAxis>
      </SpatialTransform>
    </CustomJoint>
    <CustomJoint name="hip">
      <socket_parent_frame>pelvis_offset</socket_parent_frame>
      <socket_child_frame>thigh_offset</socket_child_frame>
      <coordinates>
        <Coordinate name="flex"><default_value>0</default_value><range>-1 2</range><clamped>true</clamped></Coordinate>
        <Coordinate name="add"><default_value>0</default_value><range>-1 1</range></Coordinate>
        <Coordinate name="rot"><default_value>0</default_value><range>-1 1</range><locked>true</locked></Coordinate>
      </coordinates>
      <frames>
        <PhysicalOffsetFrame name="pelvis_offset"><socket_parent>/bodyset/pelvis</socket_parent>
          <translation>0 -0.1 0.1</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="thigh_offset"><socket_parent>/bodyset/thigh</socket_parent>
          <translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      </frames>
      <SpatialTransform>
        <TransformAxis name="rotation1"><coordinates>flex</coordinates><axis>0 0 1</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction></TransformAxis>
        <TransformAxis name="rotation2"><coordinates>add</coordinates><axis>1 0 0</axis>
          <LinearFunction name="function"><coefficients>-1 0</coefficients></LinearFunction></TransformAxis>
        <TransformAxis name="rotation3"><coordinates>rot</coordinates><axis>0 1 0</axis>
          <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction></TransformAxis>
      </SpatialTransform>
    </CustomJoint>
    <PinJoint name="knee">
      <socket_parent_frame>thigh_offset</socket_parent_frame>
      <socket_child_frame>shank_offset</socket_child_frame>
      <coordinates><Coordinate name="knee_angle"><default_value>0</default_value><range>0 2</range></Coordinate></coordinates>
      <frames>
        <PhysicalOffsetFrame name="thigh_offset"><socket_parent>/bodyset/thigh</socket_parent>
          <translation>0 -0.4 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="shank_offset"><socket_parent>/bodyset/shank</socket_parent>
          <translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      </frames>
    </PinJoint>
    <WeldJoint name="plate">
      <socket_parent_frame>shank_offset</socket_parent_frame>
      <socket_child_frame>plate_offset</socket_child_frame>
      <frames>
        <PhysicalOffsetFrame name="shank_offset"><socket_parent>/bodyset/shank</socket_parent>
          <translation>0 -0.4 0</translation><orientation>1.5707963267948966 0 0</orientation></PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="plate_offset"><socket_parent>/bodyset/marker_plate</socket_parent>
          <translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      </frames>
    </WeldJoint>
  </objects></JointSet>
  <ConstraintSet><objects>
    <CoordinateCouplerConstraint name="tie">
      <coupled_coordinates_function><LinearFunction name="f"><coefficients>0.5 0.1</coefficients></LinearFunction></coupled_coordinates_function>
      <independent_coordinate_names>knee_angle</independent_coordinate_names>
      <dependent_coordinate_name>tilt</dependent_coordinate_name>
      <scale_factor>1</scale_factor>
    </CoordinateCouplerConstraint>
  </objects></ConstraintSet>
</Model>
</OpenSimDocument>
"""


def test_tiny_model_structure_and_analytic_kinematics(tmp_path):
    p = tmp_path / "tiny.osim"
    p.write_text(TINY)
    m = read_osim(p)
    assert m.name == "tiny_leg" and m.bodies == ("pelvis", "thigh", "shank", "marker_plate")
    assert list(m.coordinates) == ["tilt", "ty", "flex", "add", "rot", "knee_angle"]
    c = m.coordinates
    assert c["ty"].motion_type == "translational" and c["flex"].motion_type == "rotational"
    assert c["flex"].clamped and not c["add"].clamped and c["rot"].locked
    assert c["ty"].default == 1.0 and c["flex"].range == (-1.0, 2.0)
    assert m.dependent()["tilt"].independent == "knee_angle"
    # Analytic: hip flexed by f about z at (0, 1-0.1, 0.1), knee flexed by k about z 0.4 below.
    f, k = 0.3, 0.5
    T = m.transforms({"flex": f, "knee_angle": k, "ty": 1.0})
    tilt = 0.5 * k + 0.1  # the coupler sets the root tilt
    Rz = lambda a: np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])  # noqa: E731
    hip = np.array([0, 1.0, 0]) + Rz(tilt) @ np.array([0, -0.1, 0.1])
    np.testing.assert_allclose(T["thigh"][0], Rz(tilt + f), atol=1e-12)
    np.testing.assert_allclose(T["thigh"][1], hip, atol=1e-12)
    np.testing.assert_allclose(T["shank"][0], Rz(tilt + f + k), atol=1e-12)
    np.testing.assert_allclose(T["shank"][1], hip + Rz(tilt + f) @ np.array([0, -0.4, 0]), atol=1e-12)
    # The weld's offset frame: body-fixed X-Y-Z orientation, translation in the shank.
    np.testing.assert_allclose(T["marker_plate"][0], Rz(tilt + f + k) @ xyz_body_fixed([np.pi / 2, 0, 0]), atol=1e-12)


def test_tiny_model_against_opensim(tmp_path):
    p = tmp_path / "tiny.osim"
    p.write_text(TINY)
    _compare_with_opensim(p, seed=1)


@pytest.mark.parametrize("model", ["rajagopal", "arm26"])
def test_forward_kinematics_equals_opensim(model, request):
    _compare_with_opensim(request.getfixturevalue(model), seed=0)


def _compare_with_opensim(path, seed):
    mine = read_osim(path)
    om = osim.Model(str(path))
    s = om.initSystem()
    cs = om.getCoordinateSet()
    assert [cs.get(i).getName() for i in range(cs.getSize())] == list(mine.coordinates)
    kinds = {1: "rotational", 2: "translational", 3: "coupled"}
    assert {cs.get(i).getName(): kinds[cs.get(i).getMotionType()] for i in range(cs.getSize())} == \
        {n: c.motion_type for n, c in mine.coordinates.items()}
    rng = np.random.default_rng(seed)
    for _ in range(4):
        vals = {}
        for n, c in mine.coordinates.items():
            lo, hi = max(c.range[0], -1.2), min(c.range[1], 1.2)
            vals[n] = float(rng.uniform(lo, hi))
        vals = {k: float(v) for k, v in mine.apply_couplers(vals).items()}
        for n, v in vals.items():
            co = cs.get(n)
            co.setLocked(s, False)
            co.setValue(s, v, False)
        om.realizePosition(s)
        T = mine.transforms(vals)
        for b in mine.bodies:
            X = om.getBodySet().get(b).getTransformInGround(s)
            R = np.array([[X.R().get(i, j) for j in range(3)] for i in range(3)])
            pos = np.array([X.p().get(i) for i in range(3)])
            np.testing.assert_allclose(T[b][0], R, atol=1e-10, err_msg=f"{path}: {b} orientation")
            np.testing.assert_allclose(T[b][1], pos, atol=1e-10, err_msg=f"{path}: {b} position")


def test_simmspline_equals_opensim():
    import xml.etree.ElementTree as ET

    rng = np.random.default_rng(3)
    for n in (2, 3, 4, 7, 13):
        x = np.cumsum(rng.uniform(0.1, 0.5, n))
        y = rng.normal(size=n)
        el = ET.fromstring(f"<SimmSpline><x>{' '.join(map(str, x))}</x><y>{' '.join(map(str, y))}</y></SimmSpline>")
        mine = parse_function(el, "test")
        ref = osim.SimmSpline()
        for a, b in zip(x, y):
            ref.addPoint(float(a), float(b))
        xs = np.linspace(x[0] - 0.3, x[-1] + 0.3, 41)
        want = np.array([ref.calcValue(osim.Vector(1, float(v))) for v in xs])
        np.testing.assert_allclose(mine(xs), want, atol=1e-12, err_msg=f"{n} knots")


@pytest.mark.parametrize("text, expected", [
    ("not xml", "not an XML file"),
    ("<OpenSimDocument Version='30000'><Model name='m'/></OpenSimDocument>", "3.x"),
    ("<foo/>", "not an OpenSim model"),
    (TINY.replace("PinJoint", "EllipsoidJoint"), "EllipsoidJoint is not supported"),
    (TINY.replace("<LinearFunction name=\"function\"><coefficients>-1 0</coefficients></LinearFunction>",
                  "<MultiVariatePolynomialFunction name=\"function\"/>"), "unsupported OpenSim function"),
])
def test_bad_models_name_the_file(tmp_path, text, expected):
    p = tmp_path / "bad.osim"
    p.write_text(text)
    with pytest.raises(InputError, match=expected) as e:
        read_osim(p)
    assert "bad.osim" in str(e.value)
