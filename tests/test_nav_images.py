"""A user's own images: `rsmp nav train --images DIR` and `rsmp nav predict IMG|DIR|REC.mcap` (rsmp_jax/nav/images.py)."""

import importlib.util
import json
import os

import cv2
import numpy as np
import pytest

from rsmp_jax.errors import UserError
from rsmp_jax.nav import efficientnet, experiment, images

COLOURS = {"blue_room": (40, 60, 200), "green_room": (40, 180, 60), "red_room": (200, 40, 40)}


def _config():
    spec = importlib.util.spec_from_file_location("nav_cfg", os.path.join(os.path.dirname(__file__), "..", "experiments", "nav.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return json.loads(json.dumps(mod.get_config("smoke")))


def _picture(rng, colour, size):
    """A noisy image of one colour with a darker stripe: any size, written as BGR like a camera file."""
    h, w = size
    img = np.clip(np.array(colour) + rng.normal(0, 25, (h, w, 3)), 0, 255).astype(np.uint8)
    x = rng.integers(0, w // 2)
    img[:, x:x + w // 6] //= 2
    return img


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("images")
    rng = np.random.default_rng(0)
    for name, colour in COLOURS.items():
        os.makedirs(root / "prm" / name)
        for i in range(12):  # images of several sizes, resized to the camera's 128 x 128
            cv2.imwrite(str(root / "prm" / name / f"{i}.png"), _picture(rng, colour, (96 + 8 * (i % 3), 160))[..., ::-1])
    work = str(tmp_path_factory.mktemp("work"))
    cfg, params = _config(), efficientnet.load_params()
    rows = experiment.train_images(cfg, str(root), work, params)
    return cfg, params, root, work, rows


def test_folder_per_class_training(trained):
    cfg, _, _, work, rows = trained
    assert set(rows) == {"prm"} and rows["prm"]["classes"] == 3 and rows["prm"]["images"] == 36
    assert rows["prm"]["test"] >= 3 and rows["prm"]["accuracy"] == 1.0  # three colours are easy
    for name in ("heads.npz", "heads_eval.npz"):
        assert os.path.getsize(os.path.join(work, name)) > 0


def test_predict_on_an_image_a_folder_and_a_recording(trained, tmp_path):
    from rsmp_jax.data.mcap_io import write_episode
    from rsmp_jax.frames import camera_to_body, intrinsics_from_hfov
    from rsmp_jax.sim.episode import Episode

    cfg, params, root, work, _ = trained
    rng = np.random.default_rng(5)
    one = tmp_path / "green.jpg"
    cv2.imwrite(str(one), _picture(rng, COLOURS["green_room"], (240, 320))[..., ::-1])
    (name, best), = experiment.predict(cfg, work, str(one), params)
    assert name == str(one) and [c for c, _ in best["prm"]][0] == "green_room" and len(best["prm"]) == 3
    assert abs(sum(p for _, p in best["prm"]) - 1.0) < 1e-4  # all three classes shown: probabilities sum to 1
    got = experiment.predict(cfg, work, str(root / "prm" / "red_room"), params, top=1)
    assert len(got) == 12 and all(b["prm"][0][0] == "red_room" for _, b in got)
    t, h, w = 3, 60, 80
    rgb = np.stack([_picture(rng, COLOURS[k], (h, w)) for k in ("blue_room", "red_room", "blue_room")])
    ep = Episode(rgb=rgb, depth=np.ones((t, h, w), np.float32), semantic=np.zeros((t, h, w), np.uint8),
                 intrinsics=intrinsics_from_hfov(w, h, np.pi / 2), cam_to_body=camera_to_body(1.0, 0.0),
                 poses=np.zeros((t, 3)), stamps=np.arange(t, dtype=np.int64) * 200_000_000, scene_seed=0, episode_seed=0)
    rec = str(tmp_path / "rec.mcap")
    write_episode(rec, ep)
    got = experiment.predict(cfg, work, rec, params, top=1)
    assert [b["prm"][0][0] for _, b in got] == ["blue_room", "red_room", "blue_room"]
    assert got[1][0] == "rec.mcap@200000000"


def test_bad_inputs_are_one_line_errors(trained, tmp_path):
    cfg, params, root, work, _ = trained
    (tmp_path / "prm" / "only_one").mkdir(parents=True)
    with pytest.raises(UserError, match="at least two class folders"):
        images.image_folder(str(tmp_path), (128, 128))
    with pytest.raises(UserError, match="no head folder"):
        images.image_folder(str(tmp_path / "prm"), (128, 128))
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(UserError, match="bad.png: not a readable image"):
        experiment.predict(cfg, work, str(bad), params)
    rec = tmp_path / "bad.mcap"
    rec.write_bytes(b"not a recording")
    with pytest.raises(UserError, match="bad.mcap: not a readable MCAP"):
        images.read_inputs(str(rec), (128, 128))
