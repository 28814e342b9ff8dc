"""`rsmp accumulate` on an MCAP recording written by the simulator's writer."""

import numpy as np
import pytest

from rsmp_jax import frames
from rsmp_jax.cli import main
from rsmp_jax.data.mcap_io import write_episode
from rsmp_jax.mapping import MapConfig
from rsmp_jax.mapping.episodes import accumulate
from rsmp_jax.sim.episode import Episode


def small_episode(semantic_value=None):
    rng = np.random.default_rng(0)
    steps, h, w = 3, 12, 16
    semantic = rng.integers(0, 27, (steps, h, w)).astype(np.uint8)
    if semantic_value is not None:
        semantic[2, 3, 4] = semantic_value
    return Episode(rgb=np.zeros((steps, h, w, 3), np.uint8), depth=rng.uniform(0.5, 3.0, (steps, h, w)).astype(np.float32),
                   semantic=semantic, intrinsics=frames.intrinsics_from_hfov(w, h, np.deg2rad(80)),
                   cam_to_body=frames.camera_to_body(1.0, 0.3), poses=np.array([[1.0, 1.0, 0.0], [1.2, 1.0, 0.1], [1.4, 1.1, 0.2]]),
                   stamps=np.arange(steps, dtype=np.int64) * 500_000_000, scene_seed=-1, episode_seed=-1)


def test_accumulate_command_writes_the_maps_of_a_recording(tmp_path, capsys):
    episode = small_episode()
    write_episode(str(tmp_path / "rec.mcap"), episode)
    assert main(["accumulate", str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "out")]) == 0
    with np.load(tmp_path / "out" / "maps.npz", allow_pickle=False) as f:
        maps, observed = f["map"], f["observed"]
        assert maps.shape == (3, 64, 64, 27) and observed.shape == (3, 64, 64) and "labels" not in f.files
    expected, expected_observed = accumulate(episode, MapConfig())  # canvas 128 already covers this trajectory
    np.testing.assert_allclose(maps, expected, atol=1e-5)
    np.testing.assert_array_equal(observed, expected_observed)
    assert observed[-1].sum() > 10
    for name in ("maps.png", "final.png"):
        assert (tmp_path / "out" / name).read_bytes()[:4] == b"\x89PNG"
    assert "3 steps" in capsys.readouterr().out


def test_predict_reads_a_recording_like_its_accumulated_maps(tmp_path, capsys):
    """`rsmp predict RUN REC.mcap` draws the same panels as predicting on `rsmp accumulate`'s maps.npz
    (no_prediction: a run without parameters, so no training is needed)."""
    write_episode(str(tmp_path / "rec.mcap"), small_episode())
    run = str(tmp_path / "run")
    assert main(["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", run]) == 0
    assert main(["accumulate", str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "acc")]) == 0
    assert main(["predict", "--run-dir", run, str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "a.png")]) == 0
    assert main(["predict", "--run-dir", run, str(tmp_path / "acc" / "maps.npz"), "--out", str(tmp_path / "b.png")]) == 0
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    with np.load(tmp_path / "a.npz", allow_pickle=False) as a, np.load(tmp_path / "b.npz", allow_pickle=False) as b:
        assert sorted(a.files) == ["index", "map", "observed", "prediction", "probabilities"]
        np.testing.assert_allclose(a["probabilities"].sum(-1), 1.0, rtol=1e-5)
        assert (a["prediction"] == a["probabilities"].argmax(-1)).all()
        np.testing.assert_array_equal(a["probabilities"], b["probabilities"])
    # the recording options of `rsmp accumulate` (topics, frames, stride) reach predict too
    capsys.readouterr()
    assert main(["predict", "--run-dir", run, str(tmp_path / "rec.mcap"), "--depth-topic", "/nope"]) == 2
    assert "missing topic /nope" in capsys.readouterr().err
    assert main(["predict", "--run-dir", run, str(tmp_path / "rec.mcap"), "--stride", "2", "--count", "9",
                 "--out", str(tmp_path / "c.png")]) == 0
    with np.load(tmp_path / "c.npz", allow_pickle=False) as c, np.load(tmp_path / "a.npz", allow_pickle=False) as a:
        steps = len(small_episode().poses)
        assert len(c["map"]) == -(-steps // 2) and len(a["map"]) == min(steps, 4)
    (tmp_path / "bad.mcap").write_bytes(b"not an mcap file")
    capsys.readouterr()
    assert main(["predict", "--run-dir", run, str(tmp_path / "bad.mcap")]) == 2
    assert "bad.mcap: not a readable MCAP file" in capsys.readouterr().err


def test_canvas_grows_with_the_trajectory():
    from rsmp_jax.mapping.episodes import fit_canvas

    config = MapConfig()
    assert fit_canvas(config, np.zeros((2, 3))) == config
    size = fit_canvas(config, np.array([[0.0, 0, 0], [10.0, 0, 0]])).canvas_size
    assert size % 16 == 0 and size * config.resolution / 2 >= 10.0 + config.depth_max


@pytest.mark.parametrize("args, message", [
    (["missing.mcap"], "missing.mcap: no such file"),
    (["rec.mcap", "--depth-topic", "/nope"], "missing topic /nope"),
    (["bad.mcap"], "bad.mcap: step 2 \\(stamp 1000000000 ns\\): semantic labels \\[40\\] outside 0..26"),
])
def test_bad_recordings_fail_with_one_line(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    write_episode("rec.mcap", small_episode())
    write_episode("bad.mcap", small_episode(semantic_value=40))
    assert main(["accumulate", *args, "--out", "out"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    import re
    assert re.search(message, err), err
    assert not (tmp_path / "out" / "maps.npz").exists()
