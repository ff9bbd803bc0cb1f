"""The UR5e assets and robot driver: URDF loading, kinematics, IK reach, motion, suction.

Fast (well under a minute): pybullet DIRECT, no rendering, small grids.
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pb = pytest.importorskip("pybullet")

from lerobot_transporter.envs import assets  # noqa: E402
from lerobot_transporter.envs.assets import meshes, ur5e  # noqa: E402
from lerobot_transporter.envs.robot import UR5e  # noqa: E402
from lerobot_transporter.geometry import matrix_to_quat, quat_angle, quat_from_yaw  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


class Sim:
    """A bare DIRECT client with gravity, 480 Hz, a ground plane and a step counter."""

    def __init__(self):
        self.client = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, -9.8, physicsClientId=self.client)
        pb.setTimeStep(1.0 / 480, physicsClientId=self.client)
        self.steps = 0
        col = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=self.client)
        self.ground = pb.createMultiBody(0, col, -1, [0, 0, 0], physicsClientId=self.client)

    def step(self) -> None:
        pb.stepSimulation(physicsClientId=self.client)
        self.steps += 1

    def close(self) -> None:
        pb.disconnect(self.client)


@pytest.fixture
def sim():
    s = Sim()
    yield s
    s.close()


@pytest.fixture
def robot(sim):
    return UR5e(sim.client, sim.step, "suction")


def _pose_errors(robot, pose):
    pos, quat = robot.tip_pose()
    return float(np.linalg.norm(pos - pose[0])), float(np.degrees(quat_angle(quat, pose[1])))


# --------------------------------------------------------------------------------------
# Assets
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", ["suction", "spatula"])
def test_urdf_loads_with_expected_joint_layout(sim, variant):
    body = pb.loadURDF(
        str(assets.ensure_assets() / ur5e.URDF_FILES[variant]), useFixedBase=True,
        flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=sim.client,
    )  # fmt: skip
    n = pb.getNumJoints(body, physicsClientId=sim.client)
    assert n == 10
    infos = [pb.getJointInfo(body, i, physicsClientId=sim.client) for i in range(n)]
    for i in ur5e.JOINT_INDICES:
        assert infos[i][2] == pb.JOINT_REVOLUTE
        assert infos[i][1].decode() == ur5e.JOINT_NAMES[i]
    assert all(info[2] == pb.JOINT_FIXED for info in infos[6:])
    names = tuple(info[12].decode() for info in infos[6:])
    assert names == ur5e.EE_LINK_NAMES[variant]
    assert infos[ur5e.TOOL0_LINK][12].decode() == "tool0"
    # Published masses made it into the model.
    for i, mass in enumerate(ur5e.LINK_MASSES):
        assert pb.getDynamicsInfo(body, i, physicsClientId=sim.client)[0] == pytest.approx(mass)


def test_forward_kinematics_matches_pybullet(sim):
    body = pb.loadURDF(
        str(assets.ensure_assets() / ur5e.URDF_FILES["suction"]), basePosition=[0.1, -0.2, 0.05],
        useFixedBase=True, physicsClientId=sim.client,
    )  # fmt: skip
    rng = np.random.default_rng(0)
    qs = rng.uniform(-np.pi, np.pi, size=(25, 6))
    batch_tip = ur5e.forward_kinematics(qs, "tip", base_position=(0.1, -0.2, 0.05))
    for k, q in enumerate(qs):
        for j in range(6):
            pb.resetJointState(body, j, q[j], physicsClientId=sim.client)
        frames = ur5e.link_frames(q, (0.1, -0.2, 0.05))
        for link in range(6):
            st = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=sim.client)
            assert np.abs(np.array(st[4]) - frames[link + 1][:3, 3]).max() < 1e-5
        for link, name in ((ur5e.TIP_LINK, "tip"), (ur5e.TOOL0_LINK, "tool0")):
            st = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=sim.client)
            t = ur5e.forward_kinematics(q, name, base_position=(0.1, -0.2, 0.05))
            assert np.abs(np.array(st[4]) - t[:3, 3]).max() < 1e-5
            rot = np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            assert np.abs(rot - t[:3, :3]).max() < 1e-5
        assert np.allclose(batch_tip[k], ur5e.forward_kinematics(q, "tip", (0.1, -0.2, 0.05)))
    # The tip is 0.12 m beyond tool0 along tool0's z axis.
    tool0 = ur5e.forward_kinematics(qs[0], "tool0")
    tip = ur5e.forward_kinematics(qs[0], "tip")
    assert np.allclose(tip[:3, 3], tool0[:3, 3] + 0.12 * tool0[:3, 2])


def test_tip_jacobian_matches_finite_differences():
    q = np.array([-3.0, -1.2, 1.5, -1.9, -1.4, 0.4])
    jac, tip = ur5e.tip_jacobian(q)
    assert np.allclose(tip, ur5e.forward_kinematics(q))
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = 1e-7
        t2 = ur5e.forward_kinematics(q + dq)
        assert np.allclose((t2[:3, 3] - tip[:3, 3]) / 1e-7, jac[:3, j], atol=1e-5)


def test_home_points_straight_down(robot):
    pos, quat = robot.tip_pose()
    assert np.allclose(pos, ur5e.HOME_TIP_POSITION, atol=1e-6)
    assert np.allclose(pos, [0.49, 0.11, 0.31], atol=0.01)
    assert quat_angle(quat, IDENTITY) < 1e-6
    home = ur5e.forward_kinematics(ur5e.HOME_JOINTS)
    assert np.allclose(home[:3, :3], np.eye(3), atol=1e-9)
    # Over the workspace footprint (x >= 0.25) the arm stays above the heightmap's z range.
    c = robot.client
    for link in range(-1, pb.getNumJoints(robot.body, physicsClientId=c)):
        lo, hi = pb.getAABB(robot.body, link, physicsClientId=c)
        if hi[0] >= 0.25:
            assert lo[2] > 0.30, f"link {link} dips to z={lo[2]:.3f} over the workspace"


def test_yaw_rotates_the_tip_about_world_z():
    for yaw in (-2.0, 0.5, 3.0):
        q = ur5e.HOME_JOINTS.copy()
        q[5] -= yaw  # wrist 3 turns the tool; with the tool down it is a world-z rotation
        t = ur5e.forward_kinematics(q)
        assert np.allclose(t[:3, 3], ur5e.HOME_TIP_POSITION, atol=1e-9)
        assert quat_angle(matrix_to_quat(t[:3, :3]), quat_from_yaw(yaw)) < 1e-9


def test_spatula_blade_faces_x_at_yaw_zero(sim):
    r = UR5e(sim.client, sim.step, "spatula")
    lo, hi = (np.array(v) for v in pb.getAABB(r.body, ur5e.EE_HEAD_LINK, physicsClientId=sim.client))
    size = hi - lo
    margin = 0.01  # pybullet pads AABBs by the collision margin
    assert size[0] < 0.005 + margin  # thin along x: the push direction
    assert 0.05 <= size[1] < 0.05 + margin  # 5 cm wide along y
    assert 0.11 <= size[2] < 0.11 + margin
    tip, quat = r.tip_pose()
    assert quat_angle(quat, IDENTITY) < 1e-6
    assert lo[2] < tip[2] < lo[2] + margin  # the tip frame is at the blade's bottom edge
    assert np.allclose((lo[:2] + hi[:2]) / 2, tip[:2], atol=1e-4)
    assert pb.getDynamicsInfo(r.body, ur5e.EE_HEAD_LINK, physicsClientId=sim.client)[1] == pytest.approx(1.0)
    assert not r.ee.check_grasp() and r.ee.held_body is None


# --------------------------------------------------------------------------------------
# IK and motion
# --------------------------------------------------------------------------------------


def _unreachable(x, y, z):
    """The documented dead zone: with the tool down the UR5e cannot reach the far corners
    at approach height (horizontal distance from the base > 0.835 m at z = 0.32)."""
    return not ur5e.tip_down_reachable((x, y, z))


def test_reach_limits():
    assert ur5e.tip_down_reach(0.01) > np.hypot(0.75, 0.5) > ur5e.tip_down_reach(0.32)
    assert ur5e.tip_down_reach(0.1) > np.hypot(0.75, 0.5)
    assert ur5e.tip_down_reach(0.32) > np.hypot(0.75, 0.36)
    assert ur5e.tip_down_reachable((0.49, 0.11, 0.31))


def test_ik_solutions_are_exact_over_the_workspace(robot):
    for x, y, z, yaw in itertools.product(
        np.linspace(0.25, 0.75, 5), np.linspace(-0.5, 0.5, 5), (0.01, 0.1, 0.32), np.linspace(-np.pi, np.pi, 5)
    ):
        robot.reset()
        pose = (np.array([x, y, z]), quat_from_yaw(yaw))
        q = robot.solve_ik(pose)
        pos_err, rot_err = ur5e.pose_error(q, _matrix(pose))
        if _unreachable(x, y, z):
            assert pos_err > 0.002  # best effort only (the arm is fully stretched)
            continue
        assert pos_err < 1e-4 and rot_err < 1e-3, (x, y, z, yaw, pos_err, rot_err)
        assert np.all(np.abs(q[2:]) <= np.pi)
        assert ur5e.IK_LOWER_LIMITS[0] <= q[0] <= ur5e.IK_UPPER_LIMITS[0]


def _matrix(pose):
    from lerobot_transporter.geometry import quat_to_matrix

    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(pose[1])
    m[:3, 3] = pose[0]
    return m


def test_movej_reaches_tip_down_poses_over_the_workspace(robot, sim):
    """After movej converges (and the world's usual settling steps) the tip is within
    2 mm and 2 degrees of every reachable tip-down pose of the grid."""
    worst = (0.0, 0.0)
    for x, y, z, yaw in itertools.product(
        (0.25, 0.5, 0.75), (-0.5, 0.0, 0.5), (0.01, 0.1, 0.32), (-np.pi, -np.pi / 2, 0.0, 3 * np.pi / 4)
    ):
        if _unreachable(x, y, z):
            continue
        robot.reset()
        pose = (np.array([x, y, z]), quat_from_yaw(yaw))
        assert robot.movep(pose, max_steps=2000), (x, y, z, yaw)
        for _ in range(10):
            sim.step()
        pos_err, rot_err = _pose_errors(robot, pose)
        worst = (max(worst[0], pos_err), max(worst[1], rot_err))
        assert pos_err < 0.002 and rot_err < 2.0, (x, y, z, yaw, pos_err, rot_err)
    assert worst[0] < 0.002


def test_movej_respects_its_step_budget(robot, sim):
    target = ur5e.HOME_JOINTS + np.array([1.0, 0.3, -0.3, 0.2, 0.0, 1.5])
    start = sim.steps
    assert robot.movej(target, max_steps=25) is False
    assert sim.steps - start == 25 and robot.last_move_steps == 25
    assert robot.movej(target, max_steps=0) is False
    assert sim.steps - start == 25
    # Converged already: True at once, no step.
    here = robot.joint_positions()
    assert robot.movej(here + 0.005) is True
    assert sim.steps - start == 25 and robot.last_move_steps == 0
    # A reachable target converges within its budget at 0.01 rad per step.
    assert robot.movej(target, max_steps=400) is True
    assert np.abs(robot.joint_positions() - target).max() < 0.01
    assert robot.last_move_steps <= int(np.linalg.norm(target - here) / 0.01) + 5


def test_reset_restores_home(robot, sim):
    robot.movep((np.array([0.6, -0.2, 0.2]), quat_from_yaw(1.0)))
    robot.reset()
    assert np.allclose(robot.joint_positions(), ur5e.HOME_JOINTS, atol=1e-9)
    for _ in range(20):
        sim.step()
    assert np.allclose(robot.joint_positions(), ur5e.HOME_JOINTS, atol=1e-3)


# --------------------------------------------------------------------------------------
# Suction
# --------------------------------------------------------------------------------------


def _box(sim, pos, size=0.04, mass=0.1):
    c = sim.client
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[size / 2] * 3, physicsClientId=c)
    return pb.createMultiBody(mass, col, -1, list(pos), physicsClientId=c)


def _descend_until_contact(robot, x, y, z0, floor=-0.01):
    z = z0
    while z > floor:
        assert robot.movep((np.array([x, y, z]), IDENTITY))
        if robot.ee.detect_contact():
            return z
        z -= 0.001
    raise AssertionError("no contact")


def test_suction_grasps_lifts_and_releases_a_box(robot, sim):
    box = _box(sim, (0.5, 0.0, 0.02))
    for _ in range(50):
        sim.step()
    assert robot.movep((np.array([0.5, 0.0, 0.1]), IDENTITY))
    robot.ee.activate([box])  # no contact yet: nothing happens
    assert not robot.ee.activated and not robot.ee.check_grasp()
    _descend_until_contact(robot, 0.5, 0.0, 0.1)
    robot.ee.activate([box])
    assert robot.ee.check_grasp() and robot.ee.held_body == box
    assert robot.movep((np.array([0.5, 0.0, 0.25]), IDENTITY))
    for _ in range(20):
        sim.step()
    box_pos = np.array(pb.getBasePositionAndOrientation(box, physicsClientId=sim.client)[0])
    tip = robot.tip_pose()[0]
    assert box_pos[2] > 0.2
    assert np.linalg.norm(box_pos[:2] - tip[:2]) < 0.005
    assert abs((tip[2] - box_pos[2]) - 0.02) < 0.005  # hanging under the cup
    assert not robot.ee.detect_contact()  # held and touching nothing
    # Move it sideways, set it down: the held box's contact is detected.
    assert robot.movep((np.array([0.55, 0.1, 0.25]), IDENTITY))
    _descend_until_contact(robot, 0.55, 0.1, 0.25)
    robot.ee.release()
    assert not robot.ee.check_grasp() and robot.ee.held_body is None
    assert robot.movep((np.array([0.55, 0.1, 0.3]), IDENTITY))
    for _ in range(200):
        sim.step()
    box_pos = np.array(pb.getBasePositionAndOrientation(box, physicsClientId=sim.client)[0])
    assert abs(box_pos[2] - 0.02) < 0.003  # resting on the ground, no longer attached
    # Ravens-style descent overshoots contact by up to one 0.01 rad chunk, pressing the
    # box into the ground; on release it may shift a little.
    assert np.linalg.norm(box_pos[:2] - [0.55, 0.1]) < 0.02


def test_movej_until_stops_at_first_contact(robot, sim):
    box = _box(sim, (0.5, 0.0, 0.02))
    for _ in range(50):
        sim.step()
    assert robot.movep((np.array([0.5, 0.0, 0.1]), IDENTITY))
    for _ in range(10):
        sim.step()
    # One slow straight move far below the box top, stopped by the first contact.
    assert robot.movep((np.array([0.5, 0.0, 0.0]), IDENTITY), speed=0.002, until=robot.ee.detect_contact)
    assert robot.ee.detect_contact()
    for _ in range(20):
        sim.step()
    tip = robot.tip_pose()[0]
    assert abs(tip[2] - 0.04) < 0.003  # stopped on the box top (z = 0.04)
    box_pos = np.array(pb.getBasePositionAndOrientation(box, physicsClientId=sim.client)[0])
    assert abs(box_pos[2] - 0.02) < 0.002


def test_suction_does_not_grasp_what_is_not_graspable(robot, sim):
    box = _box(sim, (0.45, -0.1, 0.02))
    for _ in range(50):
        sim.step()
    _descend_until_contact(robot, 0.45, -0.1, 0.08)
    robot.ee.activate([])  # touching, but not in the graspable set
    assert robot.ee.activated and not robot.ee.check_grasp() and robot.ee.held_body is None
    robot.ee.release()
    assert not robot.ee.activated
    assert box  # the box stays where it is
    # The ground (static) is never graspable either.
    _descend_until_contact(robot, 0.6, 0.2, 0.05)
    robot.ee.activate([box])
    assert not robot.ee.check_grasp()


# --------------------------------------------------------------------------------------
# Asset cache
# --------------------------------------------------------------------------------------


def test_ensure_assets_is_idempotent_and_uses_the_env_root(tmp_path, monkeypatch):
    root = tmp_path / "assets"
    monkeypatch.setenv(assets.ENV_VAR, str(root))
    assert assets.default_root() == root
    got = assets.ensure_assets()
    assert got == root.absolute()
    urdf = root / ur5e.URDF_FILES["suction"]
    assert urdf.is_file() and (root / ur5e.URDF_FILES["spatula"]).is_file()
    manifest = json.loads((root / assets.MANIFEST).read_text())
    assert manifest["source_hash"] == assets.source_hash()
    assert "ur5e/ur5e_suction.urdf" in manifest["files"]
    mtimes = {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}
    assets._READY.clear()  # forget the in-process shortcut: the manifest alone must do
    assert assets.ensure_assets() == got
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()} == mtimes
    assert assets.asset_path("ur5e/ur5e_suction.urdf") == urdf.absolute()
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary folders left behind
    # A root made by other generator sources is replaced.
    manifest["source_hash"] = "stale"
    (root / assets.MANIFEST).write_text(json.dumps(manifest))
    urdf.unlink()
    assets._READY.clear()
    assert assets.ensure_assets() == got
    assert urdf.is_file()
    assert json.loads((root / assets.MANIFEST).read_text())["source_hash"] == assets.source_hash()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["assets"]
    # A full folder that is not an asset root is never written into.
    other = tmp_path / "busy"
    other.mkdir()
    (other / "x.txt").write_text("mine")
    with pytest.raises(RuntimeError):
        assets.ensure_assets(other)


def test_ensure_assets_concurrent_processes(tmp_path):
    root = tmp_path / "shared-assets"
    code = (
        "import sys; from lerobot_transporter.envs.assets import ensure_assets; "
        "print(ensure_assets(sys.argv[1]))"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    procs = [
        subprocess.Popen([sys.executable, "-c", code, str(root)], stdout=subprocess.PIPE, env=env, text=True)
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert set(outs) == {str(root.absolute())}
    assert (root / assets.MANIFEST).is_file()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["shared-assets"]


def test_assets_package_does_not_import_pybullet():
    code = "import sys, lerobot_transporter.envs.assets as a, lerobot_transporter.envs.assets.ur5e; print('pybullet' in sys.modules)"
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


# --------------------------------------------------------------------------------------
# Meshes
# --------------------------------------------------------------------------------------


def _circle(r, n, centre=(0.0, 0.0)):
    a = np.arange(n) * 2 * np.pi / n
    return np.stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)], axis=1)


@pytest.mark.parametrize(
    "outline,holes",
    [
        (np.array([[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]]), []),
        (np.array([[0, 0.1], [0.1, 0.1], [0.1, 0], [0, 0]]), []),  # clockwise input
        (np.array([[0, 0], [3, 0], [3, 1], [1, 1], [1, 2], [2, 2], [2, 3], [1, 3], [1, 4], [3, 4], [3, 5], [0, 5]]) * 0.01, []),
        (_circle(0.05, 64), [_circle(0.03, 48)]),  # ring
        (_circle(0.05, 64), [_circle(0.015, 24, (-0.02, 0)), _circle(0.015, 24, (0.02, 0))]),
        (
            np.array([[0, 0], [4, 0], [5, 1], [5, 4], [4, 5], [5, 6], [5, 9], [4, 10], [0, 10]]) * 0.01,
            [np.array([[1, 1], [4, 1], [4, 4], [1, 4]]) * 0.01, np.array([[1, 6], [4, 6], [4, 9], [1, 9]]) * 0.01],
        ),  # a "B"
    ],
)
def test_extrude_polygon_is_watertight_with_outward_normals(outline, holes):
    h = 0.01
    verts, faces = meshes.extrude_polygon(outline, h, holes)
    area = abs(meshes.polygon_area(outline)) - sum(abs(meshes.polygon_area(x)) for x in holes)
    assert meshes.is_watertight(faces)
    assert meshes.signed_volume(verts, faces) == pytest.approx(area * h, rel=1e-9)
    pts, tris = meshes.triangulate_polygon(outline, holes)
    q = pts[tris]
    e1, e2 = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]
    tri_area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert (tri_area > 0).all() and tri_area.sum() == pytest.approx(area, rel=1e-9)


def test_extrude_random_star_polygons_with_holes():
    rng = np.random.default_rng(0)
    for trial in range(40):
        n = int(rng.integers(5, 40))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n)) if trial % 2 else np.arange(n) * 2 * np.pi / n
        if np.diff(np.append(ang, ang[0] + 2 * np.pi)).max() > 2.5:
            continue
        r = rng.uniform(0.03, 0.05, n)
        outline = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
        holes = [_circle(0.008, int(rng.integers(3, 16)))] if trial % 3 else []
        verts, faces = meshes.extrude_polygon(outline, 0.02, holes)
        area = abs(meshes.polygon_area(outline)) - sum(abs(meshes.polygon_area(x)) for x in holes)
        assert meshes.is_watertight(faces)
        assert meshes.signed_volume(verts, faces) == pytest.approx(area * 0.02, rel=1e-9)


@pytest.mark.parametrize("mesh", [meshes.cylinder(0.02, 0.05, 16), meshes.cylinder(0.02, 0.05, 12, radius_top=0.01), meshes.box((0.1, 0.2, 0.3))])
def test_primitive_meshes_are_closed(mesh):
    verts, faces = mesh
    assert meshes.is_watertight(faces)
    assert meshes.signed_volume(verts, faces) > 0


def test_write_obj_loads_in_pybullet(tmp_path, sim):
    verts, faces = meshes.extrude_polygon(_circle(0.05, 32), 0.02, [_circle(0.02, 16)])
    path = meshes.write_obj(tmp_path / "ring.obj", verts, faces)
    text = path.read_text()
    assert text.count("\nv ") == len(verts) and text.count("\nf ") == len(faces)
    vis = pb.createVisualShape(pb.GEOM_MESH, fileName=str(path), physicsClientId=sim.client)
    col = pb.createCollisionShape(
        pb.GEOM_MESH, fileName=str(path), flags=pb.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=sim.client
    )
    assert vis >= 0 and col >= 0
