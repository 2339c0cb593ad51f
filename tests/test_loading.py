"""Loading robots and the errors bad input gets."""

from __future__ import annotations

import numpy as np
import pytest

import fnftsm
from fnftsm.errors import FnftsmError

GOOD_URDF = """<?xml version="1.0"?>
<robot name="slider_pendulum">
  <link name="base"/>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="cart"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="50" velocity="2"/>
  </joint>
  <link name="cart"><inertial><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
  </inertial></link>
  <joint name="swing" type="continuous">
    <parent link="cart"/><child link="pole"/><axis xyz="0 1 0"/><limit effort="10" velocity="5"/>
  </joint>
  <link name="pole"><inertial><origin xyz="0 0 -0.5"/><mass value="1"/>
  <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/></inertial>
  <visual><geometry><cylinder radius="0.02" length="1"/></geometry></visual></link>
</robot>
"""


def test_load_urdf_file(tmp_path):
    """A URDF file written by the test loads, with a prismatic and a continuous joint."""
    path = tmp_path / "robot.urdf"
    path.write_text(GOOD_URDF)
    r = fnftsm.load_robot(path)
    assert (r.nq, r.nv) == (3, 2)
    assert r.joint_kinds == ["prismatic", "continuous"]
    np.testing.assert_array_equal(r.effort_limit, [50.0, 10.0])
    assert r.visual_model is not None and r.visual_model.ngeoms == 1


def test_unknown_name_lists_valid_names():
    """An unknown robot name raises RobotNotFoundError (a KeyError) listing valid names."""
    with pytest.raises(fnftsm.errors.RobotNotFoundError) as info:
        fnftsm.load_robot("ur55")
    msg = str(info.value)
    assert "ur55" in msg and "two_link" in msg and "panda" in msg
    assert isinstance(info.value, KeyError) and isinstance(info.value, FnftsmError)


def test_missing_urdf_names_path(tmp_path):
    """A missing URDF file names the path."""
    path = tmp_path / "nothere.urdf"
    with pytest.raises(fnftsm.errors.URDFError, match=r"nothere\.urdf.*does not exist"):
        fnftsm.load_robot(path)


def test_malformed_xml_names_parser_complaint(tmp_path):
    """Broken XML names the path and the parser's complaint."""
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'")
    with pytest.raises(fnftsm.errors.URDFError, match=r"broken.urdf.*malformed XML") as info:
        fnftsm.load_robot(path)
    assert isinstance(info.value, ValueError)


def test_invalid_urdf_names_urdfdom_complaint(tmp_path):
    """Well-formed XML that is not a valid URDF reports urdfdom's own complaint."""
    path = tmp_path / "nolimits.urdf"
    path.write_text(
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
        "<parent link='a'/><child link='b'/></joint></robot>"
    )
    with pytest.raises(fnftsm.errors.URDFError, match="does not specify limits"):
        fnftsm.load_robot(path)


def test_floating_base_refused():
    """A floating-base robot from example-robot-data is refused with a clear error."""
    with pytest.raises(fnftsm.errors.UnsupportedModelError, match="floating base"):
        fnftsm.load_robot("solo12")


def test_no_actuated_joint_refused(tmp_path):
    """A URDF with only fixed joints is refused (nv = 0)."""
    path = tmp_path / "rigid.urdf"
    path.write_text(
        "<robot name='r'><link name='a'/><link name='b'/><joint name='f' type='fixed'>"
        "<parent link='a'/><child link='b'/></joint></robot>"
    )
    with pytest.raises(fnftsm.errors.UnsupportedModelError, match="no actuated joint"):
        fnftsm.load_robot(path)


def test_unknown_lock_joint(ur5):
    """Locking a joint that does not exist lists the joints."""
    with pytest.raises(fnftsm.errors.ParameterError, match="shoulder_pan_joint"):
        fnftsm.load_robot("ur5", lock=["elbow"])


@pytest.mark.parametrize(
    ("method", "args", "bad"),
    [
        ("mass_matrix", ([0.0],), "q must have shape (2,)"),
        ("coriolis_matrix", ([0.0, 0.0], [0.0]), "v must have shape (2,)"),
        (
            "forward_dynamics",
            ([0.0, 0.0], [0.0, 0.0], [1.0, 2.0, 3.0]),
            "tau must have shape (2,), got shape (3,)",
        ),
        (
            "inverse_dynamics",
            ([0.0, 0.0], [0.0, 0.0], np.zeros((2, 1))),
            "a must have shape (2,), got shape (2, 1)",
        ),
    ],
)
def test_wrong_shapes_name_expected_and_received(two_link, method, args, bad):
    """Wrong shapes of q, v, tau, a name the expected and the received shape."""
    with pytest.raises(fnftsm.errors.ShapeError) as info:
        getattr(two_link, method)(*args)
    assert bad in str(info.value)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nonfinite_inputs_rejected(two_link, bad):
    """NaN and inf states are rejected where they would silently propagate."""
    with pytest.raises(fnftsm.errors.NonFiniteError, match="q contains NaN or inf"):
        two_link.forward_dynamics([0.0, bad], [0.0, 0.0], [0.0, 0.0])


def test_unknown_frame_lists_frames(two_link):
    """An unknown frame name lists the frames."""
    with pytest.raises(fnftsm.errors.ParameterError, match="tool"):
        two_link.frame_position([0.0, 0.0], "gripper")
