"""The kinematics layer on robots: :func:`mrsolve.models.urdf_reader.read_urdf`
turns a URDF of the ``example-robot-data`` package into a Model, and
``Skeleton.from_model`` + ``inverse_dynamics`` / ``body_kinematics`` on it
must reproduce Pinocchio's own model of the original URDF
(``pinocchio.buildModelFromUrdf(path, mimic=True)``): ``pinocchio.rnea``
with and without external forces, and the link placements, at random poses,
velocities and accelerations (fixed seed), joints matched by name.

Robots: UR5 (revolute joints, a massless ``world`` root), Panda (prismatic
fingers, one a mimic of the other), Kinova Jaco (continuous joints, which
Pinocchio parametrises by (cos q, sin q)), Baxter (inertial frames with rpy,
prismatic mimic fingers with multiplier -1), ANYmal C (joints named like
links), the Unitree G1 humanoid (29 joints, pelvis fixed), and a small
synthetic robot written to a temporary folder (oblique joint axes, joint
origins with rpy, full inertia tensors in inertial frames with rpy, a
revolute joint mimicking another with multiplier and offset). Also the
refusals (floating and planar joints, broken trees and mimics) on small
URDFs written to ``tmp_path``. Units: rad, m, s, N, N m.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from mrsolve.kinematics.inverse_dynamics import AppliedLoad, inverse_dynamics
from mrsolve.kinematics.muscle_paths import body_kinematics
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.models.exceptions import ModelFileError
from mrsolve.models.functions import LinearFunction
from mrsolve.models.model import Model
from mrsolve.models.urdf_reader import read_urdf


def _robots_dir() -> Path:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return Path("/nonexistent")
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))


ROBOTS_DIR = _robots_dir()
ROBOTS = {
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "baxter": "baxter_description/urdf/baxter.urdf",
    "anymal_c": "anymal_c_simple_description/urdf/anymal.urdf",
    "g1": "g1_description/urdf/g1_29dof_rev_1_0.urdf",
}
# Link that receives the external force in the fext test.
LOADED_LINK = {
    "ur5": "wrist_2_link",
    "panda": "panda_link6",
    "kinova": "j2s6s200_link_4",
    "baxter": "left_lower_forearm",
    "anymal_c": "LF_SHANK",
    "g1": "left_knee_link",
}
needs_robots = pytest.mark.skipif(
    not ROBOTS_DIR.is_dir(), reason="example-robot-data is not installed"
)
N_FRAMES = 6
RTOL = 1e-9
ALL_ROBOTS = [*sorted(ROBOTS), "synthetic"]
LOADED_LINK["synthetic"] = "l3"

_INERTIAL = """<inertial><origin xyz="{com}" rpy="{rpy}"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="{ixz}" iyz="{iyz}"/>
    </inertial>"""
SYNTHETIC_INERTIALS = {
    "base": dict(
        com="0 0 0.1", rpy="0 0 0", mass=5, ixx=0.1, iyy=0.1, izz=0.1, ixy=0, ixz=0, iyz=0
    ),
    "l1": dict(
        com="0.05 -0.02 0.2",
        rpy="0.3 -0.7 1.1",
        mass=2.5,
        ixx=0.09,
        iyy=0.05,
        izz=0.02,
        ixy=0.004,
        ixz=-0.003,
        iyz=0.002,
    ),
    "l2": dict(
        com="0.1 0.0 -0.05",
        rpy="-1.2 0.4 2.5",
        mass=1.7,
        ixx=0.03,
        iyy=0.011,
        izz=0.025,
        ixy=0,
        ixz=0.001,
        iyz=0,
    ),
    "l3": dict(
        com="0 0.08 0.03",
        rpy="0.9 1.3 -0.2",
        mass=0.8,
        ixx=0.004,
        iyy=0.009,
        izz=0.006,
        ixy=-0.0005,
        ixz=0,
        iyz=0.0007,
    ),
    "l4": dict(
        com="0.02 0.02 0.02",
        rpy="2.0 -0.1 0.6",
        mass=0.4,
        ixx=0.001,
        iyy=0.003,
        izz=0.002,
        ixy=0,
        ixz=0,
        iyz=0,
    ),
    "l5": dict(
        com="-0.03 0.01 0.06",
        rpy="-0.5 0.25 0.75",
        mass=0.6,
        ixx=0.002,
        iyy=0.0015,
        izz=0.004,
        ixy=0.0002,
        ixz=0,
        iyz=-0.0001,
    ),
}
SYNTHETIC = (
    '<?xml version="1.0"?>\n<robot name="synthetic">\n'
    + "".join(
        f'  <link name="{k}">{_INERTIAL.format(**v)}</link>\n'
        for k, v in SYNTHETIC_INERTIALS.items()
    )
    + """
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.2 -0.4 0.9"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.05 0.4" rpy="-0.3 0.1 0.2"/><axis xyz="0 0.28 0.96"/>
    <limit lower="-0.5" upper="0.5" effort="10" velocity="1"/></joint>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0" rpy="1.0 0.5 -0.7"/><axis xyz="0 1 0"/></joint>
  <joint name="j4" type="fixed"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.0 0.15 0.05" rpy="0.4 0.3 0.2"/></joint>
  <joint name="j5" type="revolute"><parent link="l1"/><child link="l5"/>
    <origin xyz="-0.1 0 0.25" rpy="0 0.6 0"/><axis xyz="0 0 -1"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/>
    <mimic joint="j1" multiplier="0.7" offset="0.2"/></joint>
</robot>
"""
)


@pytest.fixture(scope="module")
def synthetic_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("urdf") / "synthetic.urdf"
    p.write_text(SYNTHETIC)
    return p


def _path(robot: str, synthetic: Path | None = None) -> Path:
    if robot == "synthetic":
        assert synthetic is not None
        return synthetic
    p = ROBOTS_DIR / ROBOTS[robot]
    if not p.is_file():
        pytest.skip(f"{p} not found")
    return p


def _reference(path: Path) -> pin.Model:
    ref = pin.buildModelFromUrdf(str(path), True)
    ref.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.zeros(3))
    return ref


def _samples(model: Model, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random q [rad or m], qd, qdd, (N_FRAMES, n_coord) each."""
    rng = np.random.default_rng(seed)
    nc = len(model.coordinates)
    return (
        rng.uniform(-1.5, 1.5, (N_FRAMES, nc)),
        rng.uniform(-2.0, 2.0, (N_FRAMES, nc)),
        rng.uniform(-5.0, 5.0, (N_FRAMES, nc)),
    )


def _to_reference(ref: pin.Model, model: Model, q, qd, qdd):
    """The same states in the reference's q and v (by joint name); continuous
    joints get (cos q, sin q). Returns q_ref, v_ref, a_ref and, per model
    coordinate, its index in v_ref."""
    names = model.coordinate_names
    n = q.shape[0]
    q_ref, v_ref, a_ref = np.zeros((n, ref.nq)), np.zeros((n, ref.nv)), np.zeros((n, ref.nv))
    v_index = np.full(len(names), -1)
    for jid in range(1, ref.njoints):
        name = ref.names[jid]
        if name not in names:
            assert ref.joints[jid].shortname() == "JointModelMimic", name
            continue
        k = names.index(name)
        iq, iv, nq = ref.idx_qs[jid], ref.idx_vs[jid], ref.nqs[jid]
        if nq == 2:
            q_ref[:, iq], q_ref[:, iq + 1] = np.cos(q[:, k]), np.sin(q[:, k])
        else:
            assert nq == 1, name
            q_ref[:, iq] = q[:, k]
        v_ref[:, iv], a_ref[:, iv] = qd[:, k], qdd[:, k]
        v_index[k] = iv
    assert np.all(v_index >= 0), "every coordinate is a joint of the reference"
    assert sorted(v_index) == list(range(ref.nv))
    return q_ref, v_ref, a_ref, v_index


def _assert_close(actual: np.ndarray, expected: np.ndarray, what: str) -> float:
    """Equal to RTOL relative to the largest reference value; returns the
    relative error."""
    scale = max(float(np.abs(expected).max()), 1e-300)
    err = float(np.abs(actual - expected).max()) / scale
    assert err <= RTOL, f"{what}: relative error {err:.3g} > {RTOL}"
    return err


# ---- the model read from the URDF -----------------------------------------------------
@needs_robots
def test_ur5_model_description():
    model = read_urdf(_path("ur5"))
    assert model.name == "ur5"
    assert model.coordinate_names == (
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    )
    assert all(c.motion_type == "rotational" for c in model.coordinates)
    assert model.coordinate("elbow_joint").range == pytest.approx((-np.pi, np.pi))
    assert model.bodies[0].name == "ground" and model.bodies[1].name == "world"
    assert model.joints[0].type == "WeldJoint" and model.joints[0].child == "world"
    assert len(model.joints) == len(model.bodies) - 1
    assert model.muscles == () and model.markers == ()
    np.testing.assert_array_equal(model.gravity, [0.0, 0.0, -9.81])
    upper = model.body("upper_arm_link")
    assert upper.mass == pytest.approx(8.393)
    np.testing.assert_allclose(upper.mass_center, [0.0, 0.0, 0.28])
    lift = next(j for j in model.joints if j.name == "shoulder_lift_joint")
    assert lift.coordinates == ("shoulder_lift_joint",)
    (axis,) = lift.axes
    assert axis.kind == "rotation" and axis.coordinate == "shoulder_lift_joint"
    np.testing.assert_array_equal(axis.axis, [0.0, 1.0, 0.0])
    assert isinstance(axis.function, LinearFunction)
    assert (axis.function.slope, axis.function.intercept) == (1.0, 0.0)
    np.testing.assert_array_equal(lift.child_offset.matrix(), np.eye(4))


@needs_robots
def test_panda_mimic_and_prismatic():
    model = read_urdf(_path("panda"))
    assert "panda_finger_joint2" not in model.coordinate_names
    finger = model.coordinate("panda_finger_joint1")
    assert finger.motion_type == "translational" and finger.range == (0.0, 0.04)
    mimic = next(j for j in model.joints if j.name == "panda_finger_joint2")
    assert mimic.coordinates == ()
    (axis,) = mimic.axes
    assert axis.kind == "translation" and axis.coordinate == "panda_finger_joint1"
    np.testing.assert_array_equal(axis.axis, [0.0, -1.0, 0.0])


@needs_robots
def test_kinova_continuous_joints_are_unbounded():
    model = read_urdf(_path("kinova"))
    assert model.coordinate("j2s6s200_joint_1").range == (-np.inf, np.inf)
    assert np.isfinite(model.coordinate("j2s6s200_joint_2").range).all()


def test_inertia_rotated_into_link_frame(synthetic_urdf: Path):
    """I_link = R I R^T with R of the inertial origin's rpy (fixed x-y-z
    axes, here from SciPy); the centre of mass is the inertial origin."""
    from scipy.spatial.transform import Rotation

    model = read_urdf(synthetic_urdf)
    for name, v in SYNTHETIC_INERTIALS.items():
        body = model.body(name)
        rot = Rotation.from_euler("xyz", [float(a) for a in v["rpy"].split()]).as_matrix()
        inertia = np.array(
            [
                [v["ixx"], v["ixy"], v["ixz"]],
                [v["ixy"], v["iyy"], v["iyz"]],
                [v["ixz"], v["iyz"], v["izz"]],
            ]
        )
        np.testing.assert_allclose(body.inertia, rot @ inertia @ rot.T, rtol=0, atol=1e-16)
        np.testing.assert_array_equal(body.mass_center, [float(c) for c in v["com"].split()])
        assert body.mass == v["mass"]
    j1 = next(j for j in model.joints if j.name == "j1")
    np.testing.assert_allclose(j1.axes[0].axis, [0.6, 0.0, 0.8], rtol=0, atol=1e-16)
    np.testing.assert_array_equal(j1.parent_offset.translation, [0.1, 0.2, 0.3])


# ---- against Pinocchio's model of the original URDF -------------------------------------
@pytest.mark.parametrize("robot", ALL_ROBOTS)
def test_inverse_dynamics_equals_pinocchio_rnea(robot: str, synthetic_urdf: Path):
    path = _path(robot, synthetic_urdf)
    model = read_urdf(path)
    skel = Skeleton.from_model(model)
    ref = _reference(path)
    assert ref.nv == len(model.coordinates)
    q, qd, qdd = _samples(model, seed=20240501)
    tau = inverse_dynamics(skel, q, qd, qdd)
    q_ref, v_ref, a_ref, v_index = _to_reference(ref, model, q, qd, qdd)
    data = ref.createData()
    expected = np.array(
        [pin.rnea(ref, data, q_ref[t], v_ref[t], a_ref[t])[v_index] for t in range(N_FRAMES)]
    )
    _assert_close(tau, expected, f"{robot} inverse dynamics")
    # Gravity alone (zero velocity and acceleration).
    zero = np.zeros_like(q)
    tau_g = inverse_dynamics(skel, q, zero, zero)
    expected_g = np.array(
        [pin.computeGeneralizedGravity(ref, data, q_ref[t])[v_index] for t in range(N_FRAMES)]
    )
    _assert_close(tau_g, expected_g, f"{robot} gravity torques")


@pytest.mark.parametrize("robot", ALL_ROBOTS)
def test_link_placements_equal_pinocchio(robot: str, synthetic_urdf: Path):
    path = _path(robot, synthetic_urdf)
    model = read_urdf(path)
    skel = Skeleton.from_model(model)
    ref = _reference(path)
    q, qd, qdd = _samples(model, seed=7)
    fk = body_kinematics(skel, q, jacobians=False)
    q_ref, _, _, _ = _to_reference(ref, model, q, qd, qdd)
    data = ref.createData()
    for t in range(N_FRAMES):
        pin.framesForwardKinematics(ref, data, q_ref[t])
        for b, body in enumerate(model.bodies):
            if body.name == "ground":
                np.testing.assert_array_equal(fk.origins[t, b], np.zeros(3))
                np.testing.assert_array_equal(fk.rotations[t, b], np.eye(3))
                continue
            m = data.oMf[ref.getFrameId(body.name, pin.FrameType.BODY)]
            np.testing.assert_allclose(fk.rotations[t, b], m.rotation, rtol=0, atol=1e-12)
            np.testing.assert_allclose(fk.origins[t, b], m.translation, rtol=0, atol=1e-12)


@pytest.mark.parametrize("robot", ALL_ROBOTS)
def test_body_jacobians_equal_pinocchio(robot: str, synthetic_urdf: Path):
    """Jacobians w.r.t. the coordinates (mimic joints folded in) equal
    Pinocchio's frame Jacobians (ground axes, at the link origin)."""
    path = _path(robot, synthetic_urdf)
    model = read_urdf(path)
    skel = Skeleton.from_model(model)
    ref = _reference(path)
    q, qd, qdd = _samples(model, seed=11)
    fk = body_kinematics(skel, q, jacobians=True)
    q_ref, _, _, v_index = _to_reference(ref, model, q, qd, qdd)
    data = ref.createData()
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for t in range(2):
        pin.computeJointJacobians(ref, data, q_ref[t])
        pin.updateFramePlacements(ref, data)
        for b, body in enumerate(model.bodies[1:], start=1):
            fid = ref.getFrameId(body.name, pin.FrameType.BODY)
            j_ref = pin.getFrameJacobian(ref, data, fid, world)[:, v_index]
            np.testing.assert_allclose(fk.jacobians[t, b], j_ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("robot", ALL_ROBOTS)
def test_external_force_equals_pinocchio_rnea_with_fext(robot: str, synthetic_urdf: Path):
    """A force [N] at a point [m] plus a free torque [N m], all in ground, on
    one link: inverse_dynamics versus pinocchio.rnea with the same wrench as
    fext in the local frame of the link's parent joint."""
    path = _path(robot, synthetic_urdf)
    model = read_urdf(path)
    skel = Skeleton.from_model(model)
    ref = _reference(path)
    q, qd, qdd = _samples(model, seed=3)
    rng = np.random.default_rng(99)
    force = rng.uniform(-50.0, 50.0, (N_FRAMES, 3))
    point = rng.uniform(-1.0, 1.0, (N_FRAMES, 3))
    torque = rng.uniform(-5.0, 5.0, (N_FRAMES, 3))
    link = LOADED_LINK[robot]
    load = AppliedLoad(link, force, point, torque)
    tau = inverse_dynamics(skel, q, qd, qdd, (load,))
    tau_free = inverse_dynamics(skel, q, qd, qdd)

    q_ref, v_ref, a_ref, v_index = _to_reference(ref, model, q, qd, qdd)
    data = ref.createData()
    jid = ref.frames[ref.getFrameId(link, pin.FrameType.BODY)].parentJoint
    expected = np.zeros_like(tau)
    for t in range(N_FRAMES):
        pin.forwardKinematics(ref, data, q_ref[t])
        # The wrench about the ground origin, then moved into the joint frame.
        wrench_0 = pin.Force(force[t], torque[t] + np.cross(point[t], force[t]))
        fext = [pin.Force.Zero() for _ in range(ref.njoints)]
        fext[jid] = data.oMi[jid].actInv(wrench_0)
        expected[t] = pin.rnea(ref, data, q_ref[t], v_ref[t], a_ref[t], fext)[v_index]
    _assert_close(tau, expected, f"{robot} inverse dynamics with an external force")
    assert np.abs(tau - tau_free).max() > 1.0, "the force changes the joint torques"


# ---- refusals ----------------------------------------------------------------------------
_TWO_LINKS = """<?xml version="1.0"?>
<robot name="tiny">
  <link name="base"/>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  {joints}
</robot>
"""


def _write(tmp_path: Path, joints: str, extra_links: str = "") -> Path:
    p = tmp_path / "tiny.urdf"
    text = _TWO_LINKS.format(joints=joints)
    p.write_text(text.replace('<link name="base"/>', '<link name="base"/>' + extra_links))
    return p


@pytest.mark.parametrize("jtype", ["floating", "planar"])
def test_multi_dof_joints_refused(tmp_path: Path, jtype: str):
    p = _write(
        tmp_path,
        f'<joint name="free_base" type="{jtype}"><parent link="base"/><child link="arm"/></joint>',
    )
    with pytest.raises(ModelFileError) as info:
        read_urdf(p)
    msg = str(info.value)
    assert str(p) in msg and "free_base" in msg and jtype in msg
    assert info.value.path == str(p)


def test_unknown_joint_type_and_broken_trees_refused(tmp_path: Path):
    p = _write(
        tmp_path, '<joint name="j" type="screw"><parent link="base"/><child link="arm"/></joint>'
    )
    with pytest.raises(ModelFileError, match="unknown joint type 'screw'"):
        read_urdf(p)
    p = _write(
        tmp_path, '<joint name="j" type="fixed"><parent link="base"/><child link="leg"/></joint>'
    )
    with pytest.raises(ModelFileError, match="child link 'leg' is not a link"):
        read_urdf(p)
    p = _write(tmp_path, "")
    with pytest.raises(ModelFileError, match="one root link"):
        read_urdf(p)
    p = _write(
        tmp_path,
        '<joint name="j" type="revolute"><parent link="base"/><child link="arm"/>'
        '<axis xyz="0 0 0"/></joint>',
    )
    with pytest.raises(ModelFileError, match="zero <axis>"):
        read_urdf(p)
    with pytest.raises(ModelFileError, match="file not found"):
        read_urdf(tmp_path / "missing.urdf")


def test_mimic_chain_composes_linear_functions(tmp_path: Path):
    """q_c = 2 q_b + 0.5 and q_b = -3 q_a + 1, so q_c = -6 q_a + 2.5."""
    links = '<link name="l1"/><link name="l2"/>'
    joints = """
    <joint name="a" type="revolute"><parent link="base"/><child link="l1"/>
      <axis xyz="0 0 1"/><limit lower="-1" upper="2" effort="1" velocity="1"/></joint>
    <joint name="b" type="prismatic"><parent link="l1"/><child link="l2"/>
      <mimic joint="a" multiplier="-3" offset="1"/></joint>
    <joint name="c" type="continuous"><parent link="l2"/><child link="arm"/>
      <mimic joint="b" multiplier="2" offset="0.5"/></joint>"""
    model = read_urdf(_write(tmp_path, joints, links))
    assert model.coordinate_names == ("a",)
    assert model.coordinate("a").range == (-1.0, 2.0)
    (axis,) = next(j for j in model.joints if j.name == "c").axes
    assert axis.coordinate == "a" and axis.kind == "rotation"
    assert (axis.function.slope, axis.function.intercept) == (-6.0, 2.5)
    (axis_b,) = next(j for j in model.joints if j.name == "b").axes
    assert axis_b.kind == "translation"
    np.testing.assert_array_equal(axis_b.axis, [1.0, 0.0, 0.0])  # URDF's default axis
    skel = Skeleton.from_model(model)
    conf = skel.configuration(np.array([[0.3]]))
    by_name = {j.model_joint: k for k, j in enumerate(skel.joints)}
    assert conf.q[0, skel.q_index[by_name["c"]]] == pytest.approx(-6.0 * 0.3 + 2.5)


def test_broken_mimics_refused(tmp_path: Path):
    links = '<link name="l1"/>'
    loop = """
    <joint name="a" type="revolute"><parent link="base"/><child link="l1"/>
      <mimic joint="b"/></joint>
    <joint name="b" type="revolute"><parent link="l1"/><child link="arm"/>
      <mimic joint="a"/></joint>"""
    with pytest.raises(ModelFileError, match="mimic loop"):
        read_urdf(_write(tmp_path, loop, links))
    missing = """
    <joint name="a" type="revolute"><parent link="base"/><child link="l1"/></joint>
    <joint name="b" type="revolute"><parent link="l1"/><child link="arm"/>
      <mimic joint="nope"/></joint>"""
    with pytest.raises(ModelFileError, match="names no joint"):
        read_urdf(_write(tmp_path, missing, links))
    fixed = """
    <joint name="a" type="fixed"><parent link="base"/><child link="l1"/></joint>
    <joint name="b" type="revolute"><parent link="l1"/><child link="arm"/>
      <mimic joint="a"/></joint>"""
    with pytest.raises(ModelFileError, match="of type 'fixed'"):
        read_urdf(_write(tmp_path, fixed, links))
