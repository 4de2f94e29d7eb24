import base64

import numpy as np
import pytest

from neuroplan.kernels import primitives
from neuroplan.service.cspace.grid import Grid, OutOfRangeError, unique_cells
from neuroplan.service.cspace.obstacles import distance_function, parse_obstacle, primitive_sdf
from neuroplan.service.cspace.occupancy import CSpace, table_bytes
from neuroplan.service.planning.errors import InvalidObstacle
from neuroplan.service.view.bullet_world import BulletWorld

from .support.oracles import brute_force_occupancy, random_world

SHAPES = [
    {
        "shape": "box",
        "center": [0.5, 0.3, 0.5],
        "half_extents": [0.1, 0.15, 0.2],
        "quat": [0, 0, 0.3826834, 0.9238795],
    },
    {"shape": "sphere", "center": [0.0, -0.6, 0.9], "radius": 0.12},
    {"shape": "capsule", "p0": [0.4, -0.4, 0.2], "p1": [0.4, -0.4, 1.2], "radius": 0.05},
    {"shape": "plane", "point": [-0.55, 0, 0], "normal": [1, 0, 0]},
    {
        "shape": "points",
        "points": [[0.6, 0.0, 0.9], [0.62, 0.05, 0.95], [0.7, -0.1, 1.0]],
        "radius": 0.04,
    },
]


@pytest.mark.parametrize("obstacle", SHAPES, ids=[s["shape"] for s in SHAPES])
def test_rasterizer_equals_brute_force_puma(puma, obstacle):
    grid = Grid.for_chain(puma, (10, 9, 7))
    cs = CSpace(puma, grid)
    prims = parse_obstacle(obstacle).primitives
    want = np.flatnonzero(brute_force_occupancy(puma, grid, prims))
    got = cs.raster.rasterize(prims)
    assert 0 < want.size < grid.size
    np.testing.assert_array_equal(got, want)


def test_cells_hit_equals_brute_force(puma):
    """The cell test alone on chosen cells (what a kept path's cells are checked with) gives
    the brute force's cells, for all the shapes together and with a link's spheres left out."""
    grid = Grid.for_chain(puma, (10, 9, 7))
    cs = CSpace(puma, grid)
    prims = [parse_obstacle(o).primitives for o in SHAPES]
    want = np.zeros(grid.size, dtype=bool)
    for p in prims:
        want |= brute_force_occupancy(puma, grid, p).ravel()
    coords = np.stack(np.unravel_index(np.arange(grid.size), grid.cells), axis=1)
    got = cs.raster.cells_hit(coords, [(p, None, None) for p in prims])
    assert 0 < want.sum() < grid.size
    np.testing.assert_array_equal(got, want)
    last = np.array(puma.sphere_link) == puma.sphere_link[-1]
    some = np.random.default_rng(1).permutation(grid.size)[:200]
    alone = cs.raster.rasterize(prims[0], last)
    np.testing.assert_array_equal(
        cs.raster.cells_hit(coords[some], [(prims[0], last, None)]), np.isin(some, alone)
    )


def test_unique_cells_equals_numpy_unique():
    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 7, 5000):
        flat = rng.integers(0, 64**3, n)
        np.testing.assert_array_equal(unique_cells(flat), np.unique(flat))
        np.testing.assert_array_equal(unique_cells(np.sort(flat)[::-1]), np.unique(flat))


def test_rasterizer_equals_brute_force_planar(planar):
    grid = Grid.for_chain(planar, (24, 20))
    cs = CSpace(planar, grid)
    world = random_world(np.random.default_rng(2), 5, planar=True)
    for obstacle in world.values():
        prims = parse_obstacle(obstacle).primitives
        want = np.flatnonzero(brute_force_occupancy(planar, grid, prims))
        np.testing.assert_array_equal(cs.raster.rasterize(prims), want)


def test_rasterizer_equals_brute_force_four_joints():
    """Four grid joints: the tables of the arm (kernels/sphere_rows.py) hold three joints'
    rows, and every level still gives the cell test's cells."""
    import pybullet_data

    from neuroplan.service.robot.chain import build_chain
    from neuroplan.service.robot.urdf import load_robot

    urdf = f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf"
    panda = build_chain(load_robot(urdf), planned=[f"panda_joint{i}" for i in range(1, 5)])
    grid = Grid.for_chain(panda, (7, 6, 5, 6))
    cs = CSpace(panda, grid)
    for obstacle in SHAPES[:3]:
        prims = parse_obstacle(obstacle).primitives
        want = np.flatnonzero(brute_force_occupancy(panda, grid, prims))
        assert 0 < want.size < grid.size
        np.testing.assert_array_equal(cs.raster.rasterize(prims), want)


def test_obstacles_rasterized_together_equal_each_alone(puma):
    """One launch a level for a whole world: the same cells per obstacle as one at a time, with
    two distance fields (their values stacked), an allowed contact and an obstacle out of
    reach among them."""
    rng = np.random.default_rng(8)
    cs = CSpace(puma, Grid.for_chain(puma, (10, 9, 7)))
    shapes = [parse_obstacle(o) for o in random_world(rng, 5).values()]
    for shape in ("wall", "hollow cylinder"):
        points = _cloud(shape, 600, rng).tolist()
        shapes.append(parse_obstacle({"shape": "points", "points": points, "radius": 0.02}))
    shapes.append(parse_obstacle({"shape": "sphere", "center": [9, 9, 9], "radius": 0.1}))
    exclude = puma.sphere_segment == puma.dof  # the last link may touch obstacle 2
    batch = [
        (o.raster_primitives, exclude if i == 2 else None, o.field) for i, o in enumerate(shapes)
    ]
    together = cs.raster.rasterize_many(batch)
    alone = [cs.raster.rasterize(*b) for b in batch]
    assert all(c.size for i, c in enumerate(alone[:-1]) if i != 2) and alone[-1].size == 0
    assert alone[2].size < cs.raster.rasterize(shapes[2].raster_primitives).size
    for got, want in zip(together, alone, strict=True):
        np.testing.assert_array_equal(got, want)


def test_a_world_message_rasterizes_only_what_changed(puma):
    """A world replaced by one where two obstacles moved and one is new rasterizes those
    three, in one batch, and holds the cells a fresh rasterization of that world holds."""
    grid = Grid.for_chain(puma, 24)
    world = random_world(np.random.default_rng(9), 6)
    live = CSpace(puma, grid)
    live.replace_all(world)
    batches = []
    inner = live.raster.rasterize_many
    live.raster.rasterize_many = lambda batch: batches.append(len(batch)) or inner(batch)
    moved = dict(world)
    first, second, gone = list(world)[:3]
    for k in (first, second):
        o = world[k]
        points = {p: (np.array(o[p]) + 0.07).tolist() for p in ("center", "p0", "p1") if p in o}
        moved[k] = {**o, **points}
    del moved[gone]
    moved["new"] = {"shape": "sphere", "center": [0.4, 0.3, 0.6], "radius": 0.08}
    live.replace_all(moved)
    fresh = CSpace(puma, grid)
    fresh.replace_all(moved)
    assert batches == [3]
    np.testing.assert_array_equal(live.occupied, fresh.occupied)
    np.testing.assert_array_equal(live.count, fresh.count)


def test_obstacles_put_together_equal_each_put_alone(puma):
    """``put_many``: overlapping obstacles (cells counted once each), one moved, one held
    unchanged (not rasterized again) and new ones, in one batch, give the cells, counts and
    flipped cells that putting them one at a time gives; a bad one changes nothing."""
    grid = Grid.for_chain(puma, 24)
    world = random_world(np.random.default_rng(12), 5)
    world["gone"] = {"shape": "sphere", "center": [0.5, -0.3, 0.5], "radius": 0.1}
    one, many = CSpace(puma, grid), CSpace(puma, grid)
    one.replace_all(world)
    many.replace_all(world)
    first, second = list(world)[:2]
    o = world[first]
    puts = {
        first: {
            **o,
            **{p: (np.array(o[p]) + 0.06).tolist() for p in ("center", "p0", "p1") if p in o},
        },
        second: world[second],
        "gone": {"shape": "sphere", "center": [3.0, 3.0, 3.0], "radius": 0.1},  # out of reach
        "a": {"shape": "sphere", "center": [0.4, 0.3, 0.6], "radius": 0.1},
        "b": {"shape": "sphere", "center": [0.45, 0.3, 0.6], "radius": 0.1},  # overlaps a
    }
    before = many.occupied.reshape(-1).copy()
    for k, o in puts.items():
        one.put(k, o)
    batches = []
    inner = many.raster.rasterize_many
    many.raster.rasterize_many = lambda batch: batches.append(len(batch)) or inner(batch)
    change = many.put_many(puts)
    assert batches == [4]  # the unchanged one keeps its cells
    np.testing.assert_array_equal(many.count, one.count)
    after = many.occupied.reshape(-1)
    np.testing.assert_array_equal(change.occupied, np.flatnonzero(after & ~before))
    np.testing.assert_array_equal(change.freed, np.flatnonzero(before & ~after))
    assert change.occupied.size and change.freed.size
    revision = many.revision
    with pytest.raises(InvalidObstacle):
        many.put_many({"c": puts["a"], "d": {"shape": "sphere", "center": [0, 0, 0]}})
    assert "c" not in many.obstacles and many.revision == revision
    np.testing.assert_array_equal(many.count, one.count)


def test_incremental_equals_from_scratch(puma):
    grid = Grid.for_chain(puma, 24)
    rng = np.random.default_rng(4)
    world = random_world(rng, 6)
    live = CSpace(puma, grid)
    live.replace_all(world)
    for step in range(12):
        before = live.occupied.copy()
        key = f"o{rng.integers(0, 8)}"
        if key in world and rng.uniform() < 0.3:
            del world[key]
            change = live.remove(key)
        else:
            world[key] = random_world(rng, 1)["o0"]
            change = live.put(key, world[key])
        scratch = CSpace(puma, grid)
        scratch.replace_all(world)
        np.testing.assert_array_equal(live.occupied, scratch.occupied, err_msg=f"step {step}")
        after = live.occupied.reshape(-1)
        np.testing.assert_array_equal(
            np.sort(change.occupied), np.flatnonzero(after & ~before.reshape(-1))
        )
        np.testing.assert_array_equal(
            np.sort(change.freed), np.flatnonzero(before.reshape(-1) & ~after)
        )


def _conservative_worlds():
    rng = np.random.default_rng(21)
    worlds = [dict(enumerate(SHAPES))]
    worlds += [random_world(rng, 8) for _ in range(3)]
    return worlds


@pytest.mark.parametrize("world_index", range(4))
def test_free_cells_are_collision_free_in_pybullet(puma, world_index):
    """20,000 configurations anywhere inside free cells: PyBullet finds no contact."""
    world = {str(k): v for k, v in _conservative_worlds()[world_index].items()}
    grid = Grid.for_chain(puma, 64)
    cs = CSpace(puma, grid)
    cs.replace_all(world)
    free = np.flatnonzero(~cs.occupied.reshape(-1))
    assert free.size > 1000
    rng = np.random.default_rng(world_index)
    cells = np.array(np.unravel_index(rng.choice(free, 20_000), grid.cells)).T
    qs = grid.lower + (cells + rng.uniform(0, 1, cells.shape)) * grid.widths
    with BulletWorld(puma) as bullet:
        for k, v in world.items():
            bullet.put(k, v)
        colliding = [q for q in qs if bullet.in_collision(q)]
    assert colliding == []


def test_occupied_cells_really_collide_somewhere_near(puma):
    """Not vacuous: most occupied cells have a colliding configuration close by."""
    grid = Grid.for_chain(puma, 32)
    cs = CSpace(puma, grid)
    cs.put("b", SHAPES[0])
    occ = np.flatnonzero(cs.occupied.reshape(-1))
    rng = np.random.default_rng(0)
    with BulletWorld(puma) as bullet:
        bullet.put("b", SHAPES[0])
        hits = sum(bullet.in_collision(grid.centre(grid.unflat(c))) for c in rng.choice(occ, 300))
    assert hits > 30


@pytest.mark.parametrize(
    "msg, field",
    [
        ({"shape": "box", "center": [0, 0, float("nan")], "half_extents": [1, 1, 1]}, "center"),
        ({"shape": "box", "center": [0, 0, 0], "half_extents": [1, -1, 1]}, "half_extents"),
        ({"shape": "sphere", "center": [0, 0], "radius": 1}, "center"),
        ({"shape": "sphere", "center": [0, 0, 0], "radius": 0}, "radius"),
        ({"shape": "plane", "point": [0, 0, 0], "normal": [0, 0, 0]}, "normal"),
        ({"shape": "torus"}, "shape"),
        ({"shape": "capsule", "p0": [0, 0, 0], "p1": [0, 0, "x"], "radius": 1}, "p1"),
        ({"shape": "points", "points": [[0, 0, 0], [1, 2]], "radius": 0.1}, "points[1]"),
        ({"shape": "points", "points": [], "radius": 0.1}, "points"),
        ({"shape": "sphere", "center": [0, 0, 0], "radius": 1, "colour": "red"}, "colour"),
        ([1, 2, 3], "obstacle"),
    ],
)
def test_malformed_obstacles_name_the_field_and_change_nothing(puma, msg, field):
    cs = CSpace(puma, Grid.for_chain(puma, 8))
    cs.put("keep", SHAPES[1])
    before = cs.occupied.copy()
    with pytest.raises(InvalidObstacle) as err:
        cs.put("bad", msg)
    assert err.value.field == field
    with pytest.raises(InvalidObstacle):
        cs.replace_all({"a": SHAPES[0], "bad": msg})
    np.testing.assert_array_equal(cs.occupied, before)
    assert set(cs.obstacles) == {"keep"}


def test_seed_preset_grid(puma):
    grid = Grid.for_chain(puma, 64)
    np.testing.assert_allclose(np.degrees(grid.widths), [5, 3.90625, 3.28125])
    for q in ([0, 0, 0], [170, -45, 80]):
        grid.cell_of(np.radians(q))
    with pytest.raises(OutOfRangeError, match="outside"):
        grid.cell_of(np.radians([179, 0, 150]))


def test_a_grid_is_checked_against_the_memory_there_is(puma):
    from neuroplan.service.cspace.grid import BYTES_PER_CELL, GridTooLarge, check_fits

    check_fits((64, 64, 64), available=2**30)
    with pytest.raises(GridTooLarge) as err:
        check_fits((64, 64, 64, 64), available=2**30)
    room = 2**30 // BYTES_PER_CELL
    assert f"room for about {room:.3g} cells" in str(err.value)
    assert "(64 per joint for 4 joints)" not in str(err.value)
    assert "about 2 GiB) does not fit in the 1 GiB" in str(err.value)
    # what the rasterizer tabulates of the arm counts too, and is what the raster holds
    with pytest.raises(GridTooLarge, match=r"about 1\.03 GiB"):
        check_fits((64, 64, 64), available=2**30, fixed=2**30 - 2**20)
    cs = CSpace(puma, Grid.for_chain(puma, (10, 9, 7)))
    held = sum(t.nbytes for t in cs.raster._rows.values())
    assert held == table_bytes((10, 9, 7), puma) > 0


def _cloud(shape: str, n: int, rng) -> np.ndarray:
    """A patch of a wall, or a hollow cylinder a person's size (its box's corners empty)."""
    if shape == "wall":
        return np.column_stack([np.full(n, 0.6), rng.uniform(-0.2, 0.2, n), rng.uniform(0.6, 1, n)])
    a = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([0.6 + 0.2 * np.cos(a), 0.2 * np.sin(a), rng.uniform(0.2, 1.2, n)])


@pytest.mark.parametrize("shape", ["wall", "hollow cylinder"])
def test_a_large_cloud_occupies_exactly_the_cells_of_its_points_spheres(puma, shape):
    """2,000 points become one distance-field primitive, whose band of cells is then decided
    on the points: the cells equal those the points' own spheres occupy (with an allowed
    contact too), though the field alone occupies more; the k-d tree's distances equal the
    NumPy reference."""
    rng = np.random.default_rng(5)
    pts = _cloud(shape, 2000, rng)
    cloud = parse_obstacle({"shape": "points", "points": pts.tolist(), "radius": 0.02})
    assert cloud.coarse is not None and len(cloud.coarse) == 1
    grid = Grid.for_chain(puma, (10, 9, 7))
    for allowed in ({}, {"cloud": ["link3"]}):
        cs = CSpace(puma, grid, allowed_contacts=allowed)
        exact = cs.raster.rasterize(cloud.primitives, cs.excluded("cloud"))
        field = cs.raster.rasterize(cloud.coarse, cs.excluded("cloud"), cloud.field)
        cs.put("cloud", cloud)
        np.testing.assert_array_equal(np.flatnonzero(cs.occupied.reshape(-1)), exact)
        assert exact.size > 0 and field.size > exact.size
    probe = rng.uniform(-1, 1, (500, 3))
    np.testing.assert_allclose(
        distance_function(cloud.primitives)(probe), primitive_sdf(cloud.primitives, probe)
    )


def test_the_band_tests_sort_each_sphere_by_its_exact_distance(puma):
    """Each field cell's spheres, against the NumPy distance of their centres to the balls:
    HIT only within the test's limit, CLEAR only beyond it, UNDECIDED either way."""
    from neuroplan.kernels.cloud_band import CLEAR, HIT, UNDECIDED, band_tests

    rng = np.random.default_rng(6)
    cloud = parse_obstacle(
        {"shape": "points", "points": _cloud("hollow cylinder", 800, rng).tolist(), "radius": 0.02}
    )
    cs = CSpace(puma, Grid.for_chain(puma, (10, 9, 7)))
    cells = cs.raster.rasterize(cloud.coarse, None, cloud.field)
    coords = np.array(np.unravel_index(cells, cs.grid.cells)).T
    status, centres, limit = band_tests(cs.raster, coords, cloud.coarse, cloud.field)
    exact = primitive_sdf(cloud.primitives, centres.reshape(-1, 3)).reshape(limit.shape)
    hit = status == HIT
    assert hit.any() and (status == UNDECIDED).any()
    assert np.all(exact[hit] <= limit[hit])
    # CLEAR: beyond the limit, or not tested once the cell already had a hit
    clear = (status == CLEAR) & ~hit.any(axis=1)[:, None]
    assert np.all(exact[clear] > limit[clear])
    whole = ~hit.any(axis=1)  # cells whose every sphere was tested
    np.testing.assert_allclose(
        centres[whole], cs.raster.sphere_centres(cs.grid.centre(coords[whole]))
    )


@pytest.mark.parametrize("shape", ["wall", "hollow cylinder"])
def test_a_distance_fields_bound_never_exceeds_the_distance_and_loses_little(shape):
    """The kernel's distances to a cloud's field against the exact distances to its balls (a
    k-d tree), at probes inside the field's box and up to 0.3 m outside it: never larger, and
    inside the box smaller by at most a voxel diagonal and twice the binning offset."""
    rng = np.random.default_rng(9)
    n = 3000
    if shape == "wall":
        pts = np.column_stack([np.full(n, 0.7), rng.uniform(-0.3, 0.3, n), rng.uniform(0, 1, n)])
    else:
        a = rng.uniform(0, 2 * np.pi, n)
        pts = np.column_stack([0.6 + 0.2 * np.cos(a), 0.2 * np.sin(a), rng.uniform(0, 1.2, n)])
    cloud = parse_obstacle({"shape": "points", "points": pts.tolist(), "radius": 0.01})
    row = cloud.coarse[0]
    lower, edge, dims, offset = row[1:4], row[4], row[5:8], row[8] - 0.01
    upper = lower + dims * edge
    probes = np.vstack(
        [rng.uniform(lower, upper, (10000, 3)), rng.uniform(lower - 0.3, upper + 0.3, (10000, 3))]
    )
    bound = primitives.distances(probes, cloud.coarse, cloud.field)
    exact = distance_function(cloud.primitives)(probes)
    assert np.all(bound <= exact + 1e-9)
    inside = np.all((probes >= lower) & (probes <= upper), axis=1)
    assert np.max((exact - bound)[inside]) <= edge * np.sqrt(3) + 2 * offset + 1e-9


def _packed(cells: np.ndarray) -> str:
    return base64.b64encode(np.packbits(cells.reshape(-1)).tobytes()).decode()


def test_a_binary_cloud_is_the_same_obstacle_as_its_json_list():
    pts = np.random.default_rng(1).uniform(-0.5, 0.5, (300, 3)).astype("<f4")
    binary = parse_obstacle(
        {"shape": "points", "radius": 0.02, "points_f32": base64.b64encode(pts.tobytes()).decode()}
    )
    listed = parse_obstacle({"shape": "points", "radius": 0.02, "points": pts.tolist()})
    np.testing.assert_array_equal(binary.primitives, listed.primitives)
    np.testing.assert_array_equal(binary.raster_primitives, listed.raster_primitives)
    np.testing.assert_array_equal(binary.field, listed.field)


def test_a_voxel_map_covers_its_occupied_voxels_in_pybullet(puma):
    """A 2 cm voxel slice: no configuration in a free cell touches PyBullet's boxes of its
    occupied voxels."""
    cells = np.zeros((12, 10, 8), dtype=bool)
    cells[2:9, 3:7, 1:6] = True
    cells[5, 0, 7] = True
    voxels = {
        "shape": "voxels",
        "origin": [0.45, -0.1, 0.7],
        "resolution": 0.02,
        "dims": [12, 10, 8],
        "occupancy": _packed(cells),
    }
    o = parse_obstacle(voxels)
    assert len(o.primitives) == cells.sum()
    grid = Grid.for_chain(puma, (10, 9, 7))
    cs = CSpace(puma, grid)
    cs.put("map", o)
    free = np.argwhere(~cs.occupied)
    rng = np.random.default_rng(2)
    qs = grid.lower + (free + rng.uniform(0, 1, free.shape)) * grid.widths
    with BulletWorld(puma) as bullet:
        bullet.put("map", o)
        assert cs.occupied.sum() > 0 and sum(bullet.in_collision(q) for q in qs) == 0


@pytest.mark.parametrize(
    "msg, field",
    [
        ({"shape": "points", "radius": 0.1, "points_f32": "AAAA"}, "points_f32"),
        ({"shape": "points", "radius": 0.1, "points_f32": "not base64!"}, "points_f32"),
        (
            {
                "shape": "points",
                "radius": 0.1,
                "points_f32": base64.b64encode(np.array([0, np.nan, 0], "<f4").tobytes()).decode(),
            },
            "points_f32[0]",
        ),
        ({"shape": "points", "radius": 0.1, "points": [[0, 0, 0]], "points_f32": ""}, "points"),
        (
            {
                "shape": "voxels",
                "origin": [0, 0, 0],
                "resolution": 0.1,
                "dims": [4, 4],
                "occupancy": "",
            },
            "dims",
        ),
        (
            {
                "shape": "voxels",
                "origin": [0, 0, 0],
                "resolution": 0.1,
                "dims": [4, 4, 4],
                "occupancy": _packed(np.ones(10, dtype=bool)),
            },
            "occupancy",
        ),
        (
            {
                "shape": "voxels",
                "origin": [0, 0, 0],
                "resolution": -1,
                "dims": [1, 1, 1],
                "occupancy": "gA==",
            },
            "resolution",
        ),
    ],
)
def test_sensor_input_that_cannot_be_is_refused_by_field(msg, field):
    with pytest.raises(InvalidObstacle) as err:
        parse_obstacle(msg)
    assert err.value.field == field
