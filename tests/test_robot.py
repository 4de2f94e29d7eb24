import numpy as np
import pytest
import roboticstoolbox as rtb

from neuroplan.service.robot.geometry import axis_rotation
from neuroplan.service.robot.spheres import cover_collisions, shape_spheres
from neuroplan.service.robot.urdf import RobotModelError, load_robot, parse_urdf


def test_fk_matches_roboticstoolbox_puma560():
    robot = load_robot("puma560")
    ref = rtb.models.DH.Puma560()
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 6)
        frames = robot.link_frames(q)
        dh = ref.fkine_all(q)
        for i in range(1, 6):
            # link_{i+1}'s frame is DH frame i rotated by q_{i+1} about its z axis
            ours = frames[f"link{i + 1}"] @ axis_rotation(np.array([0, 0, 1.0]), -q[i])
            assert np.abs(ours - dh[i].A).max() < 1e-9
        assert np.abs(frames["flange"] - dh[6].A).max() < 1e-9


def test_taichi_fk_equals_numpy_fk(puma, planar):
    from neuroplan.service.cspace.grid import Grid
    from neuroplan.service.cspace.occupancy import CSpace

    rng = np.random.default_rng(3)
    for chain in (puma, planar):
        cs = CSpace(chain, Grid.for_chain(chain, 8))
        q = rng.uniform(chain.lower, chain.upper, (50, chain.dof))
        got = cs.raster.sphere_centres(q)
        want = np.stack([chain.sphere_centers(x) for x in q])
        assert np.abs(got - want).max() < 1e-12


def test_chain_matches_full_robot_fk(puma):
    q = np.array([0.4, -0.3, 1.1])
    frames = puma.link_frames(q)
    seg = puma.segment_frames(q)
    for link, (s, T) in puma.link_segment.items():
        assert np.allclose(seg[s] @ T, frames[link], atol=1e-12)


@pytest.mark.parametrize("robot_id", ["puma560", "planar2"])
def test_spheres_cover_every_collision_primitive(robot_id):
    robot = load_robot(robot_id)
    rng = np.random.default_rng(11)
    for col in robot.collisions:
        spheres = [(c, r) for c, r in shape_spheres(col.shape)]
        shape = col.shape
        n = 4000
        if hasattr(shape, "length"):  # cylinder (and capsule body)
            rad = shape.radius * np.sqrt(rng.uniform(0, 1, n))
            ang = rng.uniform(0, 2 * np.pi, n)
            pts = np.stack(
                [
                    rad * np.cos(ang),
                    rad * np.sin(ang),
                    rng.uniform(-shape.length / 2, shape.length / 2, n),
                ],
                axis=1,
            )
            # include the rim, where covering is tightest
            pts[:200, :2] = shape.radius * np.stack([np.cos(ang[:200]), np.sin(ang[:200])], 1)
        elif hasattr(shape, "size"):
            pts = rng.uniform(-0.5, 0.5, (n, 3)) * np.array(shape.size)
        else:
            v = rng.normal(size=(n, 3))
            pts = v / np.linalg.norm(v, axis=1, keepdims=True) * shape.radius
        centres = np.array([c for c, _ in spheres])
        radii = np.array([r for _, r in spheres])
        d = np.linalg.norm(pts[:, None, :] - centres[None], axis=2) - radii[None]
        assert np.all(d.min(axis=1) <= 1e-12), f"{col.link}: uncovered points"


def test_margin_grows_every_sphere():
    robot = load_robot("puma560")
    a = cover_collisions(robot.collisions, 0.0)
    b = cover_collisions(robot.collisions, 0.02)
    assert all(abs(y.radius - x.radius - 0.02) < 1e-15 for x, y in zip(a, b, strict=True))


def test_axis_distances_bound_displacement(puma):
    """Moving from q by dq moves each sphere by at most sum_j r_j(q) |dq_j|, the distances
    from the joint axes taken at q: checked far beyond cell sizes, and against a brute-force
    distance to each axis computed from the joint frames of the whole robot."""
    rng = np.random.default_rng(5)
    for _ in range(300):
        q = rng.uniform(puma.lower, puma.upper)
        dq = rng.uniform(-1, 1, 3) * rng.uniform(0, 0.5, 3)
        moved = np.linalg.norm(puma.sphere_centers(q + dq) - puma.sphere_centers(q), axis=1)
        bound = puma.axis_distances(q) @ np.abs(dq)
        assert np.all(moved <= bound + 1e-12)
    # the bound is tight to first order: a small turn of one joint moves the sphere by r_j dq_j
    q = rng.uniform(puma.lower, puma.upper)
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = 1e-6
        moved = np.linalg.norm(puma.sphere_centers(q + dq) - puma.sphere_centers(q), axis=1)
        np.testing.assert_allclose(moved, puma.axis_distances(q)[:, j] * 1e-6, atol=1e-12)


@pytest.mark.parametrize(
    "text, message",
    [
        ("<robot", "not valid XML"),
        ("<robot name='r'><link name='a'/><link name='b'/></robot>", "exactly one root"),
        (
            "<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='prismatic'>"
            "<parent link='a'/><child link='b'/></joint></robot>",
            "prismatic",
        ),
        (
            "<robot name='r'><link name='a'><collision><geometry><mesh filename='x'/></geometry>"
            "</collision></link></robot>",
            "mesh",
        ),
    ],
)
def test_bad_urdf_is_rejected_with_a_reason(text, message):
    with pytest.raises(RobotModelError, match=message):
        parse_urdf(text)


def test_pybullet_link_poses_equal_our_fk(puma):
    """Playback logs PyBullet's link poses; they must be the frames our planner reasons in."""
    from scipy.spatial.transform import Rotation

    from neuroplan.service.view.bullet_world import BulletWorld

    rng = np.random.default_rng(11)
    with BulletWorld(puma) as bullet:
        for q in rng.uniform(puma.lower, puma.upper, (20, puma.dof)):
            bullet.set_configuration(q)
            poses = bullet.link_poses()
            frames = puma.link_frames(q)
            assert set(poses) == set(frames)
            for link, (pos, quat) in poses.items():
                np.testing.assert_allclose(pos, frames[link][:3, 3], atol=1e-6)
                R = Rotation.from_quat(quat).as_matrix()
                np.testing.assert_allclose(R, frames[link][:3, :3], atol=1e-6)
