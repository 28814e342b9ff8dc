"""Simulator: seeds, scenes, relations, renderer (against a slow marcher and the scene map), episodes, CLI."""

import math
import os

import cv2
import numpy as np
import pytest

from rsmp_jax import frames
from rsmp_jax.classes import FREE_SPACE, ID, NUM_CLASSES
from rsmp_jax.cli import main
from rsmp_jax.errors import UserError
from rsmp_jax.sim.agent import navigable
from rsmp_jax.sim.checks import scene_problems
from rsmp_jax.sim.simulate import SimConfig, simulate_episode
from rsmp_jax.sim.render import Camera, render
from rsmp_jax.sim.generate import generate_scene
from rsmp_jax.sim.scene import scene_seeds

CAMERA = Camera(width=40, height=40)  # the CLI test's --size 40 reuses its compiled renderer
CONFIG = SimConfig(camera=CAMERA, steps=6)


@pytest.fixture(scope="session")
def scenes():
    return [generate_scene(s) for s in scene_seeds("test", 10)]


@pytest.fixture(scope="session")
def episode(scenes):
    return simulate_episode(scenes[0], 11, CONFIG)


def test_split_seeds_are_disjoint_and_checked():
    seeds = {split: set(scene_seeds(split, 500)) for split in ("train", "val", "test")}
    assert not seeds["train"] & seeds["val"] and not seeds["train"] & seeds["test"] and not seeds["val"] & seeds["test"]
    with pytest.raises(UserError, match="unknown split"):
        scene_seeds("holdout", 3)
    with pytest.raises(UserError):
        scene_seeds("train", -1)


def test_scene_is_deterministic_by_seed(scenes):
    again = generate_scene(scenes[0].seed)
    for name in ("labels", "heights", "bottoms", "material", "floor_material"):
        assert np.array_equal(getattr(again, name), getattr(scenes[0], name))
    assert again.rooms == scenes[0].rooms
    assert not np.array_equal(scenes[1].labels.shape, scenes[0].labels.shape) or \
        not np.array_equal(scenes[1].labels, scenes[0].labels)


def test_scenes_pass_checks_and_cover_all_classes_and_room_types(scenes):
    for scene in scenes:
        assert scene_problems(scene) == []
        assert scene.resolution <= 0.1
    present = set(np.unique(np.concatenate([s.labels.ravel() for s in scenes])))
    assert present == set(range(NUM_CLASSES))
    kinds = {room.kind for s in scenes for room in s.rooms}
    assert kinds == {"kitchen", "living", "dining", "bedroom", "bathroom", "office", "gym", "corridor"}


def test_generation_gives_up_after_bounded_retries_naming_seed_and_reasons(monkeypatch):
    import rsmp_jax.sim.generate as house

    calls = []

    def failing(rng):
        calls.append(1)
        return {"problems": ["kitchen: no free wall for the counter"]}

    monkeypatch.setattr(house, "build_house", failing)
    with pytest.raises(UserError, match=r"scene seed 42: .*3 attempts.*kitchen: no free wall"):
        generate_scene(42, max_attempts=3)
    assert len(calls) == 3


def test_checks_reject_an_unreachable_room(scenes):
    scene = scenes[0]
    labels, heights = scene.labels.copy(), scene.heights.copy()
    a, b, c, d = scene.rooms[0].box
    heights[a - 2:c + 2, b - 2:d + 2] = scene.ceiling_height  # wall the room in completely
    heights[a:c, b:d] = 0.0
    labels[a - 2:c + 2, b - 2:d + 2] = ID["structure"]
    labels[a:c, b:d] = FREE_SPACE
    walled = type(scene)(labels=labels, heights=heights, material=scene.material, resolution=scene.resolution,
                         rooms=scene.rooms, seed=scene.seed)
    assert any("not reachable" in p for p in scene_problems(walled))


RELATIONS = [  # (object, anchor classes, radius m): objects lie near an anchor far more often than chance
    ("chair", ("table",), 0.5), ("stool", ("counter",), 0.3), ("cushion", ("sofa", "bed"), 0.1),
    ("towel", ("shower", "bathtub", "sink", "gym_equipment"), 0.7), ("toilet", ("sink",), 0.4),
    ("chest_of_drawers", ("bed",), 0.3), ("appliances", ("counter",), 0.7), ("gym_equipment", ("seating",), 1.0),
]


@pytest.mark.parametrize("name, anchors, radius", RELATIONS)
def test_relations_hold_statistically(scenes, name, anchors, radius):
    """P(an object has an anchor within radius) against P(a free floor cell has one)."""
    near_obj, near_free = [], []
    for scene in scenes:
        anchor = np.isin(scene.labels, [ID[a] for a in anchors])
        if not anchor.any():
            continue
        dist = cv2.distanceTransform((~anchor).astype(np.uint8), cv2.DIST_L2, 5) * scene.resolution
        count, objects = cv2.connectedComponents((scene.labels == ID[name]).astype(np.uint8))
        near_obj += [dist[objects == k].min() <= radius for k in range(1, count)]
        near_free.append(dist[scene.labels == FREE_SPACE] <= radius)
    assert len(near_obj) >= 5, f"only {len(near_obj)} {name} objects"
    p_obj, p_free = np.mean(near_obj), np.concatenate(near_free).mean()
    assert p_obj > 0.5 and p_obj > 4.0 * p_free, (p_obj, p_free)


@pytest.mark.parametrize("name, kinds", [("picture", None), ("fireplace", ("living",)), ("plant", None)])
def test_objects_stand_against_walls(scenes, name, kinds):
    """Pictures hang on walls, fireplaces stand on living-room walls, plants in corners (at walls)."""
    touching = total = 0
    for scene in scenes:
        for room in scene.rooms:
            a, b, c, d = room.box
            count, objects = cv2.connectedComponents((scene.labels[a:c, b:d] == ID[name]).astype(np.uint8))
            for k in range(1, count):
                rows, cols = np.nonzero(objects == k)
                total += 1
                touching += (kinds is None or room.kind in kinds) and (
                    rows.min() == 0 or cols.min() == 0 or rows.max() == c - a - 1 or cols.max() == d - b - 1)
    assert total >= 5 and touching >= 0.95 * total, (touching, total)


def _bbox(mask):
    rows, cols = np.nonzero(mask)
    return rows.min(), cols.min(), rows.max() + 1, cols.max() + 1


def test_tv_faces_the_sofa(scenes):
    facing = total = 0
    for scene in scenes:
        for room in scene.rooms:
            a, b, c, d = room.box
            labels = scene.labels[a:c, b:d]
            if room.kind != "living" or not (labels == ID["tv_monitor"]).any() or not (labels == ID["sofa"]).any():
                continue
            tv, sofa = _bbox(labels == ID["tv_monitor"]), _bbox(labels == ID["sofa"])
            horizontal = tv[3] - tv[1] > tv[2] - tv[0]  # the screen's long axis lies along the columns
            across = (0, 2) if horizontal else (1, 3)
            gap = abs((tv[across[0]] + tv[across[1]]) - (sofa[across[0]] + sofa[across[1]])) / 2 * scene.resolution
            parallel = (sofa[3] - sofa[1] > sofa[2] - sofa[0]) == horizontal
            total += 1
            facing += parallel and gap > 1.5  # the screen faces the sofa across the room
    assert total >= 4 and facing >= 0.8 * total, (facing, total)


def _slow_depth(scene, pose, camera, v, u):
    """March pixel (v, u)'s ray in 2 mm steps: first point inside a solid, below the floor or above
    the ceiling -> z-depth (0 beyond max_depth)."""
    k = camera.intrinsics()
    ray_o = np.array([(u + 0.5 - k[0, 2]) / k[0, 0], (v + 0.5 - k[1, 2]) / k[1, 1], 1.0])
    ext = frames.camera_to_body(camera.height_m, camera.pitch)
    ray_b = ext[:3, :3] @ ray_o
    c, s = math.cos(pose[2]), math.sin(pose[2])
    ray_w = np.array([c * ray_b[0] - s * ray_b[1], s * ray_b[0] + c * ray_b[1], ray_b[2]])
    z = np.arange(1, int(camera.max_depth / 0.002)) * 0.002  # z-depth samples
    p = np.array([pose[0], pose[1], camera.height_m])[None] + z[:, None] * ray_w[None]
    r = np.floor(p[:, 1] / scene.resolution).astype(int)
    q = np.floor(p[:, 0] / scene.resolution).astype(int)
    inside = (r >= 0) & (r < scene.shape[0]) & (q >= 0) & (q < scene.shape[1])
    r, q = np.clip(r, 0, scene.shape[0] - 1), np.clip(q, 0, scene.shape[1] - 1)
    solid = ~inside | ((p[:, 2] >= scene.bottoms[r, q]) & (p[:, 2] <= scene.heights[r, q]) & (scene.heights[r, q] > 0))
    hit = solid | (p[:, 2] <= 0) | (p[:, 2] >= scene.ceiling_height)
    first = np.flatnonzero(hit)
    return z[first[0]] if first.size else 0.0


@pytest.mark.parametrize("pitch", [0.0, 0.35])
def test_renderer_matches_a_slow_marcher(scenes, episode, pitch):
    scene, rng = scenes[0], np.random.default_rng(0)
    if pitch == 0:  # the episode's frames (rendered in columns)
        camera, t = CAMERA, int(rng.integers(episode.steps))
        pose, depth = episode.poses[t], episode.depth[t]
    else:  # a tilted camera is rendered ray by ray
        camera, pose = Camera(width=12, height=10, pitch=pitch), episode.poses[0]
        depth = render(scene, pose, camera)["depth"]
    pixels = rng.integers(0, [camera.height, camera.width], size=(40, 2))
    slow = np.array([_slow_depth(scene, pose, camera, v, u) for v, u in pixels])
    fast = depth[pixels[:, 0], pixels[:, 1]]
    assert np.mean(np.abs(fast - slow) < 0.01) >= 0.95, np.c_[fast, slow]


def test_column_and_per_ray_rendering_agree(scenes, episode):
    slow = render(scenes[0], episode.poses[:1], CAMERA, per_ray=True)
    assert np.allclose(episode.depth[:1], slow["depth"], atol=1e-4)
    assert np.mean(episode.semantic[:1] == slow["semantic"]) > 0.999
    assert np.abs(episode.rgb[:1].astype(int) - slow["rgb"]).max() <= 1
    assert not render(scenes[0], episode.poses, CAMERA)["overflow"].any()


def _world_points(ep, t, beyond=0.0):
    """World (x, y) and height z of every pixel's back-projected point, pushed `beyond` m deeper."""
    k, depth = ep.intrinsics, ep.depth[t] + beyond
    v, u = np.meshgrid(np.arange(depth.shape[0]) + 0.5, np.arange(depth.shape[1]) + 0.5, indexing="ij")
    optical = np.stack([(u - k[0, 2]) / k[0, 0] * depth, (v - k[1, 2]) / k[1, 1] * depth, depth], -1)
    body = optical @ ep.cam_to_body[:3, :3].T + ep.cam_to_body[:3, 3]
    xy = frames.body_to_world_2d(ep.poses[t], body[..., :2])
    return xy, body[..., 2]


def test_backprojected_pixels_land_in_cells_of_their_label(scenes, episode):
    scene = scenes[0]
    exact = near = total = 0
    padded = np.pad(scene.labels, 1)
    for t in range(episode.steps):
        _, z = _world_points(episode, t)
        xy, _ = _world_points(episode, t, beyond=2e-3)  # just inside the surface that was hit
        valid = episode.depth[t] > 0
        on_plane = valid & (episode.semantic[t] == FREE_SPACE)  # floor and ceiling
        assert np.all((np.abs(z[on_plane]) < 2e-3) | (np.abs(z[on_plane] - scene.ceiling_height) < 2e-3))
        solid = valid & ~on_plane
        r = np.floor(xy[..., 1] / scene.resolution).astype(int)[solid]
        c = np.floor(xy[..., 0] / scene.resolution).astype(int)[solid]
        label = episode.semantic[t][solid]
        exact += np.sum(scene.labels[r, c] == label)
        neighbours = np.stack([padded[r + 1 + dr, c + 1 + dc] for dr in (-1, 0, 1) for dc in (-1, 0, 1)])
        near += np.sum((neighbours == label).any(axis=0))
        total += solid.sum()
    assert total > 0.3 * episode.depth.size
    assert exact >= 0.99 * total and near == total


def test_episode_is_deterministic_and_collision_free(scenes, episode):
    again = simulate_episode(scenes[0], 11, CONFIG)
    for name in ("rgb", "depth", "semantic", "poses", "stamps", "intrinsics", "cam_to_body"):
        assert np.array_equal(getattr(again, name), getattr(episode, name))
    assert episode.rgb.shape == (6, 40, 40, 3) and episode.rgb.dtype == np.uint8
    assert episode.depth.max() <= CAMERA.max_depth and episode.semantic.max() < NUM_CLASSES
    nav = navigable(scenes[0], CONFIG.agent_radius_m)
    cells = np.floor(episode.poses[:, 1::-1] / scenes[0].resolution).astype(int)
    assert nav[cells[:, 0], cells[:, 1]].all()
    moves = np.diff(episode.poses, axis=0)
    step = np.hypot(moves[:, 0], moves[:, 1])
    turn = np.abs((moves[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    forward = np.isclose(step, CONFIG.forward_m) & (turn < 1e-9)
    turned = (step < 1e-9) & (turn >= CONFIG.turn_min - 1e-9) & (turn <= CONFIG.turn_max + 1e-9)
    assert np.all(forward | turned)
    assert episode.scene_seed == scenes[0].seed and episode.episode_seed == 11


def test_noise_changes_recordings_but_not_the_start(scenes, episode):
    noisy = simulate_episode(scenes[0], 11, SimConfig(camera=CAMERA, steps=6, pose_noise_m=0.02,
                                                       pose_noise_rad=0.01, depth_noise=0.02))
    assert np.array_equal(noisy.poses[0], episode.poses[0]) and not np.allclose(noisy.poses, episode.poses)
    valid = episode.depth > 0
    assert np.array_equal(noisy.depth > 0, valid) and not np.allclose(noisy.depth, episode.depth)
    assert np.array_equal(noisy.semantic, episode.semantic)


@pytest.mark.parametrize("argv, message", [
    (["--split", "holdout", "--episodes", "2"], "unknown split"),
    (["--split", "val", "--episodes", "-3"], "--episodes"),
    (["--split", "val", "--episodes", "2", "--workers", "0"], "--workers"),
])
def test_cli_rejects_bad_input_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "episodes"
    assert main(["simulate", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rsmp: error:") and message in err and "\n" not in err
    assert not out.exists()


def test_cli_rejects_unwritable_output(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["simulate", "--split", "val", "--episodes", "1", "--out", str(blocker / "sub")]) == 2
    assert "file is a file, not a folder" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["file"]


def test_cli_simulates_resumes_and_previews(tmp_path):
    from rsmp_jax.data.mcap_io import read_episode

    out, png = tmp_path / "eps", tmp_path / "preview.png"
    argv = ["simulate", "--split", "val", "--episodes", "3", "--episodes-per-scene", "2", "--out", str(out),
            "--size", "40", "--steps", "6"]  # the shapes of CAMERA and CONFIG: no new compilation
    assert main(argv + ["--preview", str(png)]) == 0
    assert sorted(os.listdir(out)) == ["simulate.json", "val_000000.mcap", "val_000001.mcap", "val_000002.mcap"]
    names = sorted(os.listdir(out))[1:]
    assert png.stat().st_size > 10_000 and not [n for n in os.listdir(tmp_path) if n.startswith(".tmp")]
    first = read_episode(str(out / names[0]))
    assert first.steps == 6 and first.rgb.shape[1:3] == (40, 40)
    assert first.scene_seed == scene_seeds("val", 1)[0]
    (out / names[1]).unlink()
    stamp = (out / names[0]).stat().st_mtime_ns
    assert main(argv) == 0  # resumes: remakes only the missing one, identically
    assert (out / names[0]).stat().st_mtime_ns == stamp
    assert main(["preview", str(out / names[2]), "--out", str(tmp_path / "p2.png")]) == 0
    assert (tmp_path / "p2.png").stat().st_size > 10_000
    (tmp_path / "bad.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\0" * 50)
    assert main(["preview", str(tmp_path / "bad.mcap"), "--out", str(tmp_path / "p3.png")]) == 2
    assert not (tmp_path / "p3.png").exists()
    assert np.array_equal(read_episode(str(out / names[1])).depth,
                          simulate_episode(generate_scene(first.scene_seed), first.scene_seed * 1000 + 1,
                                           CONFIG).depth)
