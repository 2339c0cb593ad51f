"""Physical validity at load: masses, inertias, axes, gravity, locks, singular mass matrices, mimic joints."""

from __future__ import annotations

import io
import re
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import fnftsm
from fnftsm.dynamics.loading import robot_catalog
from fnftsm.errors import (
    FnftsmError,
    MimicJointError,
    ModelTooLargeError,
    PhysicalModelError,
    UnsupportedModelError,
    URDFError,
)

INERTIA = "ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' izz='0.1'"


def arm_urdf(
    mass: str = "1",
    inertia: str = INERTIA,
    axis: str = "0 0 1",
    tip: str = "",
    prefix: str = "",
) -> str:
    """A two-joint arm; ``tip`` adds XML after link b (e.g. a massless moving or fixed leaf)."""
    return f"""{prefix}<robot name='arm'>
  <link name='base'/>
  <link name='a'><inertial><mass value='2'/><inertia {INERTIA}/></inertial></link>
  <link name='b'><inertial><origin xyz='0.5 0 0'/><mass value='{mass}'/><inertia {inertia}/></inertial></link>
  <joint name='j1' type='revolute'><parent link='base'/><child link='a'/><axis xyz='0 1 0'/>
    <limit lower='-3' upper='3' effort='100' velocity='5'/></joint>
  <joint name='j2' type='revolute'><parent link='a'/><child link='b'/><origin xyz='1 0 0'/><axis xyz='{axis}'/>
    <limit lower='-3' upper='3' effort='100' velocity='5'/></joint>
  {tip}
</robot>
"""


def write(tmp_path: Path, text: str, name: str = "arm.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_valid_arm_loads(tmp_path):
    """The reference arm of these tests is valid and loads (so every refusal below is caused by its one change)."""
    r = fnftsm.load_robot(write(tmp_path, arm_urdf()), geometry=False)
    assert r.nv == 2


def test_nan_mass_refused_not_zeroed(tmp_path):
    """A NaN mass, which urdfdom reports on stderr and replaces by 0 kg, is refused with urdfdom's complaint."""
    with pytest.raises(URDFError, match=r"mass \[nan\] is not a float"):
        fnftsm.load_robot(write(tmp_path, arm_urdf(mass="nan")), geometry=False)


def test_negative_mass_refused_naming_link(tmp_path):
    """A negative mass names the link, the value and the rule."""
    with pytest.raises(PhysicalModelError, match=r"joint 'j2' \(links \['b'\]\): mass -1.0 kg is negative") as info:
        fnftsm.load_robot(write(tmp_path, arm_urdf(mass="-1")), geometry=False)
    assert isinstance(info.value, ValueError) and isinstance(info.value, FnftsmError)


@pytest.mark.parametrize(
    ("inertia", "rule"),
    [
        ("ixx='0.1' ixy='0' ixz='0' iyy='0.1' iyz='0' izz='0.5'", "triangle inequality"),
        ("ixx='0.1' ixy='0' ixz='0' iyy='-0.1' iyz='0' izz='0.1'", "not positive semi-definite"),
        ("ixx='0.1' ixy='0.2' ixz='0' iyy='0.1' iyz='0' izz='0.1'", "not positive semi-definite"),
    ],
)
def test_unphysical_inertia_of_moving_body_refused(tmp_path, inertia, rule):
    """Rotational inertias that no rigid body has (indefinite, or breaking I1 + I2 >= I3) are refused."""
    with pytest.raises(PhysicalModelError, match=rule) as info:
        fnftsm.load_robot(write(tmp_path, arm_urdf(inertia=inertia)), geometry=False)
    assert "'j2'" in str(info.value) and "'b'" in str(info.value)


def test_unphysical_inertia_welded_to_base_is_harmless(tmp_path):
    """A bad inertia on a link welded to the fixed base never moves: it does not block loading (real URDFs have it)."""
    tip = (
        "<link name='antenna'><inertial><mass value='0.01'/>"
        "<inertia ixx='-1e-8' ixy='0' ixz='0' iyy='1e-8' iyz='0' izz='1e-8'/></inertial></link>"
        "<joint name='weld' type='fixed'><parent link='base'/><child link='antenna'/></joint>"
    )
    assert fnftsm.load_robot(write(tmp_path, arm_urdf(tip=tip)), geometry=False).nv == 2


@pytest.mark.parametrize(("axis", "error"), [("0 0 0", PhysicalModelError), ("nan 0 1", URDFError)])
def test_zero_or_nan_axis_refused(tmp_path, axis, error):
    """A zero joint axis is refused naming the joint and the rule; a NaN axis with urdfdom's complaint."""
    with pytest.raises(error, match=r"axis.*j2|j2.*axis"):
        fnftsm.load_robot(write(tmp_path, arm_urdf(axis=axis)), geometry=False)


def test_nan_gravity_and_lock_values_refused(tmp_path):
    """Gravity and lock positions must be finite."""
    path = write(tmp_path, arm_urdf())
    with pytest.raises(PhysicalModelError, match="gravity"):
        fnftsm.load_robot(path, gravity=float("nan"), geometry=False)
    with pytest.raises(FnftsmError, match="gravity"):
        fnftsm.load_robot(path, gravity=[0.0, np.inf, -9.81], geometry=False)
    with pytest.raises(PhysicalModelError, match="lock values"):
        fnftsm.load_robot(path, lock={"j2": float("nan")}, geometry=False)


MASSLESS_TIP = (
    "<link name='flap'/><joint name='j3' type='revolute'><parent link='b'/><child link='flap'/>"
    "<axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint>"
)


def test_singular_mass_matrix_names_joint_and_suggests_lock(tmp_path):
    """A moving joint whose subtree has no inertia makes M singular: refused naming it, and locking it fixes it."""
    path = write(tmp_path, arm_urdf(tip=MASSLESS_TIP))
    with pytest.raises(PhysicalModelError) as info:
        fnftsm.load_robot(path, geometry=False)
    msg = str(info.value)
    assert "singular" in msg and "'j3'" in msg and "lock=['j3']" in msg and "'j1'" not in msg
    assert fnftsm.load_robot(path, lock=["j3"], geometry=False).nv == 2


def test_zero_mass_fixed_leaf_is_legal(tmp_path):
    """A zero-mass tool frame on a fixed joint (common in real URDFs) is legal."""
    tip = "<link name='tool'/><joint name='t' type='fixed'><parent link='b'/><child link='tool'/></joint>"
    r = fnftsm.load_robot(write(tmp_path, arm_urdf(tip=tip)), geometry=False)
    assert "tool" in r.frame_names()


def test_armature_makes_a_massless_joint_legal():
    """Rotor armature on a joint without link inertia keeps M positive definite (the fix the message offers)."""
    model = fnftsm.load_robot("two_link", geometry=False).model
    model.inertias[2] = pin.Inertia.Zero()
    with pytest.raises(PhysicalModelError, match="'joint2'"):
        fnftsm.RobotModel(model, name="x", source="x")
    model.armature = np.array([0.0, 0.01])
    assert fnftsm.RobotModel(model, name="x", source="x").nv == 2


def test_bravo7_fingers_locked_by_default_refused_without():
    """bravo7_gripper's fingers carry no inertia: locked by default; with lock=[] the refusal names them."""
    r = fnftsm.load_robot("bravo7_gripper", geometry=False)
    assert set(r.spec["lock"]) == {"bravo_finger1_joint", "bravo_finger2_joint"}
    with pytest.raises(PhysicalModelError, match=r"bravo_finger1_joint.*bravo_finger2_joint.*lock="):
        fnftsm.load_robot("bravo7_gripper", lock=[], geometry=False)


MIMIC_TIP = (
    "<link name='c'><inertial><mass value='1'/><inertia " + INERTIA + "/></inertial></link>"
    "<joint name='j3' type='revolute'><parent link='b'/><child link='c'/><axis xyz='0 0 1'/>"
    "<limit lower='-3' upper='3' effort='10' velocity='5'/><mimic joint='j2' multiplier='-2' offset='0.1'/></joint>"
)


def test_mimic_joint_refused_with_lock_fix(tmp_path):
    """A free mimic follower is refused (never silently independent), naming both joints and the lock fix."""
    path = write(tmp_path, arm_urdf(tip=MIMIC_TIP))
    with pytest.raises(MimicJointError, match=r"'j3' mimics 'j2'.*lock=\['j2', 'j3'\]") as info:
        fnftsm.load_robot(path, geometry=False)
    assert isinstance(info.value, UnsupportedModelError)


def test_locked_mimic_follower_sits_where_its_leader_puts_it(tmp_path):
    """Locking leader and follower by name puts the follower at multiplier * leader + offset."""
    path = write(tmp_path, arm_urdf(tip=MIMIC_TIP))
    r = fnftsm.load_robot(path, lock={"j2": 0.5, "j3": -0.9}, geometry=False)
    assert r.spec["lock"] == {"j2": 0.5, "j3": -0.9}  # explicit values are kept as given
    r = fnftsm.load_robot(path, lock=["j2", "j3"], geometry=False)
    np.testing.assert_allclose(r.spec["lock"]["j3"], -2.0 * r.spec["lock"]["j2"] + 0.1, rtol=0, atol=1e-15)


def test_panda_mimic_fingers():
    """The Panda loads with its fingers locked (nv = 7); with lock=[] its mimic finger is refused."""
    r = fnftsm.load_robot("panda", geometry=False)
    assert r.nv == 7 and set(r.spec["lock"]) == {"panda_finger_joint1", "panda_finger_joint2"}
    with pytest.raises(MimicJointError, match="panda_finger_joint2' mimics 'panda_finger_joint1"):
        fnftsm.load_robot("panda", lock=[], geometry=False)


def test_lock_glob_patterns_equal_explicit_names():
    """A glob pattern locks the same joints as the names it matches; a pattern matching nothing lists the joints."""
    a = fnftsm.load_robot("panda", lock=["panda_finger_*"], geometry=False)
    b = fnftsm.load_robot("panda", lock=["panda_finger_joint1", "panda_finger_joint2"], geometry=False)
    assert a.spec["lock"] == b.spec["lock"]
    with pytest.raises(fnftsm.errors.ParameterError, match=r"'wrist_\*'.*glob.*panda_joint1"):
        fnftsm.load_robot("panda", lock=["wrist_*"], geometry=False)


def test_lock_continuous_joint_by_value():
    """A continuous joint (nq = 2) can be locked by angle; the reduced model keeps the other joints."""
    k = fnftsm.load_robot("kinova", geometry=False)
    cont = next(n for n, kind in zip(k.joint_names, k.joint_kinds, strict=True) if kind == "continuous")
    r = fnftsm.load_robot("kinova", lock={cont: 0.3}, geometry=False)
    assert r.nv == k.nv - 1 and r.spec["lock"] == {cont: 0.3}


def test_rebuild_keeps_an_empty_lock():
    """A recorded empty lock rebuilds with nothing locked (not the defaults); a default lock rebuilds the same."""
    r = fnftsm.load_robot("ur5", lock=[], geometry=False)
    assert fnftsm.dynamics.rebuild_robot(r.spec, geometry=False).nv == 6
    p = fnftsm.load_robot("panda", geometry=False)
    assert fnftsm.dynamics.rebuild_robot(p.spec, geometry=False).spec["lock"] == p.spec["lock"]


@pytest.mark.parametrize("spec", [None, 3, ""])
def test_load_robot_bad_spec(spec):
    """load_robot(None), a number or an empty string is a ParameterError naming what to pass."""
    with pytest.raises(fnftsm.errors.ParameterError, match="robot"):
        fnftsm.load_robot(spec)  # type: ignore[arg-type]


def test_huge_model_is_a_clear_memory_error():
    """A 2000-joint chain, whose Pinocchio data cannot be allocated, is a ModelTooLargeError (a MemoryError).

    The model is built with Pinocchio's API: as a URDF it is refused before parsing (too many links).
    """
    from fnftsm.dynamics.robot import RobotModel

    model = pin.Model()
    parent = 0
    for i in range(2000):
        parent = model.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])), f"j{i}")
        model.appendBodyToJoint(parent, pin.Inertia.FromBox(1.0, 0.1, 0.1, 0.1), pin.SE3.Identity())
    with pytest.raises(ModelTooLargeError, match=r"nv = 2000.*lock") as info:
        RobotModel(model, name="big", source="big")
    assert isinstance(info.value, MemoryError)


def test_sdf_refused_cleanly(tmp_path):
    """An SDF file and example-robot-data's SDF model (cassie) are refused with one clear error, not ImportError."""
    with pytest.raises(URDFError, match="SDF"):
        fnftsm.load_robot(write(tmp_path, "<sdf version='1.6'><model name='m'/></sdf>", "m.urdf"))
    with pytest.raises(UnsupportedModelError, match=r"SDF model.*fixed-base"):
        fnftsm.load_robot("cassie")


BILLION_LAUGHS = (
    '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
    '<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">]><robot name="&c;"><link name="x"/></robot>'
)
EXTERNAL = '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><robot name="&x;"/>'


@pytest.mark.parametrize("text", [BILLION_LAUGHS, EXTERNAL])
def test_entity_declarations_refused(tmp_path, text):
    """Entity-expansion and external-entity documents are refused before any parser expands them."""
    with pytest.raises(URDFError, match="entity"):
        fnftsm.load_robot(write(tmp_path, text))


def test_marker_search_spans_block_boundaries(tmp_path, monkeypatch):
    """The byte search finds a marker cut by a block boundary (each block keeps the previous one's tail)."""
    import fnftsm.dynamics.urdf as urdf

    monkeypatch.setattr(urdf, "BLOCK", 16)
    path = write(tmp_path, "x" * 13 + "<mimic joint='a'/>" + "y" * 40 + "<!ENT" + "ITY", "m.txt")
    assert urdf.find_markers(path) == {urdf.MIMIC, urdf.ENTITY}
    assert urdf.find_markers(write(tmp_path, "z" * 100, "n.txt")) == set()


def test_huge_comment_is_read(tmp_path):
    """A URDF behind a comment far larger than the search block loads (the pre-check does not parse it)."""
    from fnftsm.dynamics.urdf import BLOCK

    big = "<!--" + "x" * (BLOCK + 1000) + "-->"
    r = fnftsm.load_robot(write(tmp_path, arm_urdf(prefix="<?xml version='1.0'?>\n" + big + "\n")), geometry=False)
    assert r.joint_names == ["j1", "j2"]


def test_urdfdom_nonfatal_errors_refused(tmp_path):
    """Errors urdfdom recovers from silently (an unparsable inertia entry) are refused with its message."""
    bad = "ixx='abc' ixy='0' ixz='0' iyy='0.1' iyz='0' izz='0.1'"
    with pytest.raises(URDFError, match="ixx is not a valid double"):
        fnftsm.load_robot(write(tmp_path, arm_urdf(inertia=bad)), geometry=False)


def test_robots_listing_marks_refused_models():
    """`fnftsm robots` lists loadable names one per line and marks the floating-base and SDF models apart."""
    from fnftsm.cli import main

    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["robots"]) == 0
    lines = buf.getvalue().splitlines()
    listed = [line.split()[0] for line in lines if not line.startswith("#")]
    refused = [n for line in lines if line.startswith("#") for n in line.split(":", 1)[1].split()]
    catalog = robot_catalog()
    assert set(listed) == {n for n, k in catalog.items() if k == "fixed"}
    assert set(refused) == {n for n, k in catalog.items() if k != "fixed"}
    assert "solo12" in refused and "cassie" in refused and "ur5" in listed
    for name in ("solo12", "cassie"):
        with pytest.raises(UnsupportedModelError):
            fnftsm.load_robot(name)


def test_random_perturbation_rejects_nan_and_bad_seed():
    """RandomPerturbation checks its bounds and seed at construction (NaN com was a silent NaN plant)."""
    for kwargs, pattern in [
        ({"com": float("nan")}, "com"),
        ({"com": -0.1}, "com"),
        ({"mass": float("nan")}, "mass"),
        ({"inertia": 1.0}, "inertia"),
        ({"seed": 1.5}, "seed"),
        ({"seed": -1}, "seed"),
    ]:
        with pytest.raises(fnftsm.errors.ParameterError, match=pattern):
            fnftsm.dynamics.RandomPerturbation(**kwargs)


def test_payload_checked_at_construction():
    """A payload with a negative, zero or NaN mass, or a NaN offset, is refused when it is built."""
    for mass in (-1.0, 0.0, float("nan")):
        with pytest.raises(fnftsm.errors.ParameterError, match=re.escape("Payload.mass")):
            fnftsm.Payload("tool", mass)
    with pytest.raises(FnftsmError, match=r"Payload\.offset"):
        fnftsm.Payload("tool", 1.0, (0.0, float("nan"), 0.0))


def test_perturbed_plant_is_checked(two_link):
    """A perturbation that would give a body an unphysical c.o.m. (NaN) or friction (negative) is refused."""
    with pytest.raises(FnftsmError, match="com_shift"):
        fnftsm.perturb(two_link, com_shift={"link2": [np.nan, 0.0, 0.0]})
    with pytest.raises(FnftsmError, match="viscous"):
        fnftsm.perturb(two_link, viscous=-1.0)
    model = pin.Model(two_link.model)
    model.inertias[1] = pin.Inertia(-1.0, np.zeros(3), np.eye(3))
    with pytest.raises(PhysicalModelError, match="negative"):
        fnftsm.RobotModel(model, name="x", source="x")


def test_cli_lock_replaces_defaults(tmp_path):
    """`simulate --lock` alone locks nothing (the Panda's mimic finger: one-line refusal); a glob locks its matches."""
    import os
    import subprocess
    import sys

    env = dict(os.environ)
    base = [sys.executable, "-m", "fnftsm", "simulate", "--robot", "panda", "--duration", "0.01"]
    bad = subprocess.run([*base, "--lock", "--out", str(tmp_path / "a")], env=env, capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "mimics" in bad.stderr and "--lock" in bad.stderr
    good = subprocess.run(
        [*base, "--lock", "panda_finger_*", "--out", str(tmp_path / "b")], env=env, capture_output=True, text=True
    )
    assert good.returncode == 0, good.stderr
    assert (tmp_path / "b" / "run.npz").exists()


def test_mimic_relations_ignore_comments_and_read_attributes(tmp_path):
    """Mimic relations come from <joint> elements only (not comments), with multiplier and offset defaults."""
    from fnftsm.dynamics.urdf import mimic_relations

    text = (
        "<robot name='r'><!-- <joint name='c'><mimic joint='x'/></joint> -->"
        "<joint name='a' type='revolute'/>"
        '<joint name="b" type="revolute"><parent link="p"/><mimic joint="a" multiplier="2.5"/></joint>'
        "<joint name='d' type='prismatic'><mimic joint='a' offset='-0.1'></mimic></joint></robot>"
    )
    assert mimic_relations(write(tmp_path, text)) == {"b": ("a", 2.5, 0.0), "d": ("a", 1.0, -0.1)}
