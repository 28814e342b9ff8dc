"""Mapping: projection, pooling, registration, Bayesian accumulation and GT crops against
geometry and against the slow per-cell references in rsmp_jax.mapping.reference."""

import jax
import numpy as np
import pytest

from rsmp_jax import frames
from rsmp_jax.classes import NUM_CLASSES, VOID
from rsmp_jax.errors import UserError
from rsmp_jax.mapping import MapConfig, bayes_accumulate, reference
from rsmp_jax.mapping.accumulator import accumulate_episodes
from rsmp_jax.mapping.episodes import ground_truth, validate_episode
from rsmp_jax.mapping.pooling import pool_labels
from rsmp_jax.mapping.projection import point_cells
from rsmp_jax.mapping.registration import warp

SMALL = MapConfig(map_size=16, canvas_size=24)  # small enough for the per-cell references
C = NUM_CLASSES


@pytest.fixture(scope="module")
def cells_fn():
    return jax.jit(point_cells, static_argnums=3)


def yawed_camera(height, pitch, yaw, offset=(0.0, 0.0)):
    """A 6-DoF camera: frames.camera_to_body, then turned by `yaw` about body z and moved."""
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.eye(4)
    turn[:2, :2] = [[c, -s], [s, c]]
    turn[:2, 3] = offset
    return turn @ frames.camera_to_body(height, pitch)


def render_box_face(k, cam_to_body, shape, face_x, y_range, z_range):
    """Analytic z-depth of the plane body-x = face_x, kept inside y_range x z_range (else 0)."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w] + 0.5
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(k).T  # optical, z = 1
    rays_b = rays @ cam_to_body[:3, :3].T
    t = (face_x - cam_to_body[0, 3]) / rays_b[..., 0]
    hit = cam_to_body[:3, 3] + t[..., None] * rays_b
    inside = (t > 0) & (hit[..., 1] >= y_range[0]) & (hit[..., 1] <= y_range[1]) \
        & (hit[..., 2] >= z_range[0]) & (hit[..., 2] <= z_range[1])
    return np.where(inside, t, 0.0).astype(np.float32), inside


@pytest.mark.parametrize("yaw", [0.0, np.pi / 2])
def test_projection_of_a_known_box_lands_where_geometry_says(cells_fn, yaw):
    cfg = MapConfig()
    k = frames.intrinsics_from_hfov(80, 60, np.deg2rad(90))
    cam = yawed_camera(1.0, np.deg2rad(15), yaw)
    # The box's face, 2 m ahead of the camera's heading: rotate the scene with the camera.
    rot = np.eye(4)
    rot[:2, :2] = [[np.cos(-yaw), -np.sin(-yaw)], [np.sin(-yaw), np.cos(-yaw)]]
    depth, inside = render_box_face(k, rot @ cam, (60, 80), 2.0, (-0.5, 0.5), (0.2, 1.2))
    assert inside.sum() > 200
    depth[0, 0], depth[1, 0], depth[2, 0] = np.nan, np.inf, -1.0  # no return, never points
    cells = np.asarray(cells_fn(depth, k, cam, cfg))
    kept = cells < 64 * 64
    assert kept.sum() == inside.sum()
    rows, cols = cells[kept] // 64, cells[kept] % 64
    if yaw == 0.0:  # 2 m ahead = 20 rows up; y in [-0.5, 0.5] = columns 27..37
        assert set(rows) == {12} and cols.min() == 27 and cols.max() == 37
    else:  # camera looks left: 2 m to the left = 20 columns left; y in [-0.5, 0.5] ahead/behind
        assert set(cols) == {12} and rows.min() == 27 and rows.max() == 37


def test_depth_range_and_height_band_drop_points(cells_fn):
    k = frames.intrinsics_from_hfov(40, 30, np.deg2rad(90))
    cam = frames.camera_to_body(1.0, 0.0)
    depth, inside = render_box_face(k, cam, (30, 40), 2.0, (-1, 1), (0.0, 2.0))
    cfg = MapConfig(height_min=0.5, height_max=1.5)
    cells = np.asarray(cells_fn(depth, k, cam, cfg))
    z = 1.0 - (np.mgrid[0:30, 0:40][0] + 0.5 - 15) / k[1, 1] * depth  # optical y down -> body z
    expect = inside & (z >= 0.5) & (z <= 1.5)
    np.testing.assert_array_equal(cells < 64 * 64, expect.reshape(-1))
    assert (np.asarray(cells_fn(depth, k, cam, MapConfig(depth_max=1.9))) == 64 * 64).all()


def test_projection_equals_per_pixel_reference(cells_fn):
    rng = np.random.default_rng(0)
    k = frames.intrinsics_from_hfov(24, 18, np.deg2rad(70))
    cam = yawed_camera(0.8, 0.3, 0.4, offset=(0.1, -0.05))
    depth = rng.uniform(-0.5, 3.0, (18, 24)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.1] = np.nan
    fast = np.asarray(cells_fn(depth, k, cam, SMALL))
    np.testing.assert_array_equal(fast, reference.point_cells(depth, k, cam, SMALL))
    assert 0 < (fast < 16 * 16).sum() < fast.size


def test_pooling_equals_loop_reference_and_unseen_cells_are_uniform():
    rng = np.random.default_rng(1)
    cells = rng.integers(0, 16 * 16 + 1, 3000)
    cells[cells > 100] = 16 * 16  # most cells unseen
    labels = rng.integers(0, C, 3000)
    grid, seen = jax.jit(pool_labels, static_argnums=(2, 3))(cells, labels, SMALL, C)
    ref_grid, ref_seen = reference.pool_labels(cells, labels, SMALL, C)
    np.testing.assert_allclose(grid, ref_grid, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(seen, ref_seen)
    unseen = ref_seen == 0
    assert unseen.sum() > 100 and np.allclose(np.asarray(grid)[unseen], 1.0 / C, atol=1e-7)
    np.testing.assert_allclose(np.asarray(grid).sum(-1), 1.0, atol=1e-5)


def test_bayes_accumulate_equals_step_by_step_numpy_product():
    rng = np.random.default_rng(2)
    grids = rng.dirichlet(np.full(C, 0.3), size=(2, 6, 4, 5)).astype(np.float32)
    grids[0, 2, 0, 0] = 0.0  # an all-zero cell must not give NaN
    grids[0, 2, 0, 0, 3] = 1.0
    out = np.asarray(bayes_accumulate(grids))
    np.testing.assert_allclose(out, reference.bayes_accumulate(grids.astype(np.float64)), rtol=2e-4, atol=1e-6)


def test_bayes_accumulate_is_safe_over_long_peaked_episodes():
    grids = np.full((1, 300, 2, 2, C), 1e-4, np.float32)
    grids[..., 5] = 1.0
    grids[0, 150:, 1, 1, 5], grids[0, 150:, 1, 1, 6] = 1e-4, 1.0  # evidence flips half-way
    out = np.asarray(bayes_accumulate(grids))
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out.sum(-1), 1.0, atol=1e-5)
    assert out[0, -1, 0, 0].argmax() == 5 and out[0, 149, 1, 1].argmax() == 5 and abs(out[0, 299, 1, 1, 6] - 0.5) < 1e-3


@pytest.fixture(scope="module")
def warp_fn():
    return jax.jit(warp, static_argnums=(3, 4))


def test_warp_equals_per_cell_reference(warp_fn):
    rng = np.random.default_rng(3)
    grid = rng.dirichlet(np.ones(C), size=(16, 16)).astype(np.float32)
    src, dst = np.array([2.0, 1.0, 0.3]), np.array([2.4, 0.7, -0.9])
    fill = np.full(C, 1.0 / C, np.float32)
    fast = np.asarray(warp_fn(grid, src, dst, (24, 24), 0.1, fill))
    np.testing.assert_allclose(fast, reference.warp(grid, src, dst, (24, 24), 0.1, fill), atol=2e-5)


def test_registration_round_trips(warp_fn):
    rng = np.random.default_rng(4)
    fill = np.full(C, 1.0 / C, np.float32)
    grid = np.tile(fill, (16, 16, 1))
    grid[4:12, 4:12] = rng.dirichlet(np.full(C, 0.2), size=(8, 8))  # observed centre, uniform edge
    first = np.array([5.0, 5.0, 0.4])
    # Cell-aligned motion (whole cells, quarter turns): exact both ways.
    here = first + np.array([0.3 * np.cos(0.4) - 0.2 * np.sin(0.4), 0.3 * np.sin(0.4) + 0.2 * np.cos(0.4), np.pi / 2])
    back = warp_fn(warp_fn(grid, here, first, (32, 32), 0.1, fill), first, here, (16, 16), 0.1, fill)
    np.testing.assert_allclose(back, grid, atol=1e-5)
    # Any motion: bilinear reproduces fields linear in space, so a smooth map survives away from the edges.
    rows, cols = np.mgrid[0:16, 0:16]
    smooth = fill + 0.01 * ((rows - 8)[..., None] * np.linspace(-1, 1, C) + (cols - 8)[..., None] * np.linspace(1, -1, C) ** 3)
    here = np.array([5.17, 4.81, 1.1])
    back = np.asarray(warp_fn(warp_fn(smooth.astype(np.float32), here, first, (40, 40), 0.1, fill), first, here,
                              (16, 16), 0.1, fill))
    np.testing.assert_allclose(back[2:-2, 2:-2], smooth[2:-2, 2:-2], atol=1e-5)
    assert np.abs(back[0] - smooth[0]).max() > 1e-3  # the edge does interpolate with the outside


def synthetic_episode(steps=4, seed=5):
    """A corridor of labelled stripes seen by a camera moving and turning along it."""
    rng = np.random.default_rng(seed)
    h, w = 12, 16
    k = frames.intrinsics_from_hfov(w, h, np.deg2rad(80))
    cam = frames.camera_to_body(0.9, np.deg2rad(25))
    poses = np.stack([np.linspace(1.0, 1.4, steps), np.linspace(2.0, 2.1, steps), np.linspace(0, 0.5, steps)], 1)
    depth = rng.uniform(0.3, 1.5, (steps, h, w)).astype(np.float32)
    depth[:, 0, :3] = 0.0
    semantic = (np.arange(w)[None, None, :] // 3 + rng.integers(0, 2, (steps, h, 1))).astype(np.uint8)
    return {"depth": depth, "semantic": semantic, "pose": poses}, {"intrinsics": k, "cam_to_body": cam}


def test_accumulated_episode_equals_per_cell_reference():
    config = MapConfig(map_size=16, canvas_size=48)  # steps touch a 32-cell window of the canvas
    assert config.window_size == 32
    frames_, camera = synthetic_episode(steps=5)
    frames_["pose"][3:, 0] += 1.2  # a jump that moves the window across the canvas
    batched = {key: np.asarray(v)[None] for key, v in frames_.items()}
    maps, observed = accumulate_episodes(batched, {key: v[None] for key, v in camera.items()}, config, C)
    ref_maps, ref_observed = reference.accumulate_episode(frames_, camera, config, C)
    maps, observed = np.asarray(maps[0]), np.asarray(observed[0])
    # a seen-weight within float error of the threshold may flip a cell (then uniform in one of them)
    same = observed == ref_observed
    assert (~same).sum() <= 2 and observed.sum() > 20
    np.testing.assert_allclose(maps[same], ref_maps[same], atol=2e-4)
    np.testing.assert_allclose(maps.sum(-1), 1.0, atol=1e-5)


def test_ground_truth_crop_is_the_scene_under_the_agent():
    scene = np.full((60, 80), 17, np.uint8)  # 0.05 m cells: 4 m x 3 m of free space
    scene[20:30, 50:60] = 3  # a table at x in [2.5, 3.0), y in [1.0, 1.5)
    cfg = MapConfig(map_size=16)
    poses = np.array([[2.01, 1.26, 0.0], [2.76, 0.52, np.pi / 2]])
    gt = ground_truth(scene, 0.05, poses, cfg)
    for pose, crop in zip(poses, gt):
        np.testing.assert_array_equal(crop, reference.ground_truth_crop(scene, 0.05, pose, cfg))
    assert gt[0][8, 8] == 17 and gt[0][8 - 6, 8] == 3  # 0.6 m ahead lies the table
    assert gt[1][8 - 6, 8] == 3 and gt[1][8 + 6, 8] == VOID  # facing +y; 0.6 m behind is outside


class FakeEpisode:
    def __init__(self, **overrides):
        steps = 3
        self.depth = np.ones((steps, 6, 8), np.float32)
        self.semantic = np.zeros((steps, 6, 8), np.uint8)
        self.rgb = np.zeros((steps, 6, 8, 3), np.uint8)
        self.intrinsics = frames.intrinsics_from_hfov(8, 6, 1.2)
        self.cam_to_body = frames.camera_to_body(1.0, 0.2)
        self.poses = np.zeros((steps, 3))
        self.stamps = np.arange(steps, dtype=np.int64) * 100
        self.__dict__.update(overrides)


@pytest.mark.parametrize("overrides, message", [
    ({"semantic": np.full((3, 6, 8), 27, np.uint8)}, "step 0 \\(stamp 0 ns\\): semantic labels \\[27\\] outside 0..26"),
    ({"stamps": np.array([0, 200, 100])}, "step 2: stamp 100 ns is not after 200 ns"),
    ({"poses": np.zeros((2, 3))}, "poses must be \\(3, 3\\)"),
    ({"poses": np.array([[0, 0, 0], [np.nan, 0, 0], [0, 0, 0]])}, "step 1: pose .* not finite"),
    ({"intrinsics": frames.intrinsics_from_hfov(16, 12, 1.2)}, "principal point .* does not match its CameraInfo"),
    ({"semantic": np.zeros((3, 6, 9), np.uint8)}, "semantic images .* do not match depth"),
])
def test_bad_episodes_are_rejected_naming_the_source_and_step(overrides, message):
    validate_episode(FakeEpisode(), "good.mcap")
    with pytest.raises(UserError, match="^bad.mcap: " + message):
        validate_episode(FakeEpisode(**overrides), "bad.mcap")
