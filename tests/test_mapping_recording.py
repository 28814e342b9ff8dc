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
        assert sorted(a.files) == ["frame", "index", "map", "observed", "poses", "prediction", "probabilities",
                                   "resolution", "stamps"]
        np.testing.assert_allclose(a["poses"], small_episode().poses, atol=1e-12)
        assert float(a["resolution"]) == 0.1 and str(a["frame"]) == "map"
        np.testing.assert_allclose(a["probabilities"].sum(-1), 1.0, rtol=1e-5)
        assert (a["prediction"] == a["probabilities"].argmax(-1)).all()
        np.testing.assert_array_equal(a["probabilities"], b["probabilities"])
    # the recording options of `rsmp accumulate` (topics, frames, stride) reach predict too
    capsys.readouterr()
    assert main(["predict", "--run-dir", run, str(tmp_path / "rec.mcap"), "--depth-topic", "/nope"]) == 2
    err = capsys.readouterr().err
    # an unknown topic's error lists the file's topics with their message types
    assert "missing topic /nope" in err and "/camera/depth/image_raw (sensor_msgs/msg/Image)" in err
    assert "/tf (tf2_msgs/msg/TFMessage)" in err
    assert main(["predict", "--run-dir", run, str(tmp_path / "rec.mcap"), "--stride", "2", "--count", "9",
                 "--out", str(tmp_path / "c.png")]) == 0
    with np.load(tmp_path / "c.npz", allow_pickle=False) as c, np.load(tmp_path / "a.npz", allow_pickle=False) as a:
        steps = len(small_episode().poses)
        assert len(c["map"]) == -(-steps // 2)
        assert len(a["map"]) == steps and a["index"].tolist() == list(range(steps))  # by default every frame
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


def decoded_messages(path) -> dict:
    """{topic: [decoded messages]} of an MCAP, read with the mcap library's reader and ROS 2 decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    found = {}
    with open(path, "rb") as stream:
        for _, channel, _, message in make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            found.setdefault(channel.topic, []).append(message)
    return found


def yaw_of(q) -> float:
    return 2 * np.arctan2(q.z, q.w)


def test_predict_and_accumulate_write_world_frame_maps_that_the_mcap_reader_reads(tmp_path, capsys):
    """Every frame has an OccupancyGrid and a foxglove Grid (input and prediction) whose pose and resolution
    place each cell where rsmp_jax.frames puts the egocentric cell it holds (a cell-by-cell reference)."""
    from rsmp_jax.classes import COLORS
    from rsmp_jax.data.map_mcap import OCCUPANCY

    episode = small_episode()
    write_episode(str(tmp_path / "rec.mcap"), episode)
    run = str(tmp_path / "run")
    assert main(["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", run]) == 0
    assert main(["predict", "--run-dir", run, str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "pred.mcap")]) == 0
    assert main(["accumulate", str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "acc.mcap")]) == 0
    with np.load(tmp_path / "pred.npz", allow_pickle=False) as f:
        maps, observed, prediction, poses = f["map"], f["observed"], f["prediction"], f["poses"]
        probabilities = f["probabilities"]
    res, (h, w) = 0.1, maps.shape[1:3]
    # the world position of each egocentric cell's centre, the slow way
    cells = np.stack(np.meshgrid(np.arange(h), np.arange(w), indexing="ij"), axis=-1).astype(float)
    body = frames.ego_cell_to_body(cells, (h, w), res)
    messages = decoded_messages(tmp_path / "pred.mcap")
    assert {len(v) for v in messages.values()} == {len(episode.poses)}
    assert set(messages) == {"/rsmp/pose", "/rsmp/input/occupancy", "/rsmp/input/grid", "/rsmp/prediction/occupancy",
                             "/rsmp/prediction/grid"}
    for t, pose in enumerate(episode.poses):
        world = frames.body_to_world_2d(pose, body)  # (h, w, 2)
        for layer, classes, seen in (("input", maps[t].argmax(-1), observed[t]), ("prediction", prediction[t], None)):
            occupancy, grid = messages[f"/rsmp/{layer}/occupancy"][t], messages[f"/rsmp/{layer}/grid"][t]
            info = occupancy.info
            assert occupancy.header.frame_id == grid.frame_id == "map"
            assert (info.width, info.height, grid.column_count) == (h, w, h)
            assert np.isclose(info.resolution, res) and grid.cell_size.x == grid.cell_size.y == res
            for origin in (info.origin, grid.pose):
                assert np.isclose(yaw_of(origin.orientation), pose[2])
            want = OCCUPANCY[classes] if seen is None else np.where(seen, OCCUPANCY[classes], -1)
            rgba = np.concatenate([COLORS[classes], np.full((h, w, 1), 255)], -1)
            if seen is not None:
                rgba = rgba * seen[..., None]
            data = np.array(occupancy.data, np.int8).reshape(info.height, info.width)
            cell_bytes = np.frombuffer(bytes(grid.data), np.uint8).reshape(w, h, grid.cell_stride)
            c, s = np.cos(pose[2]), np.sin(pose[2])
            for j in range(0, w, 7):  # grid row j, column i: its centre in the world, from the message alone
                for i in range(0, h, 5):
                    gx, gy = (i + 0.5) * res, (j + 0.5) * res
                    xy = np.array([info.origin.position.x + c * gx - s * gy, info.origin.position.y + s * gx + c * gy])
                    r, k = np.unravel_index(np.argmin(np.hypot(*(world - xy).transpose(2, 0, 1))), (h, w))
                    assert np.hypot(*(world[r, k] - xy)) < 1e-6
                    assert data[j, i] == want[r, k]
                    assert (cell_bytes[j, i, 1:5] == rgba[r, k]).all()
                    if layer == "prediction":
                        assert cell_bytes[j, i, 0] == classes[r, k]
                        confidence = cell_bytes[j, i, 5:9].copy().view("<f4")[0]
                        assert np.isclose(confidence, probabilities[t, r, k].max())
    accumulated = decoded_messages(tmp_path / "acc.mcap")
    assert sorted(accumulated) == ["/rsmp/input/grid", "/rsmp/input/occupancy", "/rsmp/pose"]
    assert [m.data for m in accumulated["/rsmp/input/occupancy"]] == [m.data for m in messages["/rsmp/input/occupancy"]]
    capsys.readouterr()
    assert main(["predict", "--run-dir", run, str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "p.jpg")]) == 2
    assert ".png (panels) or an .mcap" in capsys.readouterr().err
    assert main(["predict", "--run-dir", run, str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "p.mcap"),
                 "--beside", "shipped"]) == 2
    assert "--beside adds PNG columns" in capsys.readouterr().err


def rewrite(source, target, change) -> None:
    """Copy an MCAP message by message (mcap reader -> mcap_ros2 writer), `change(topic, message)` applied."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.writer import Writer

    with open(source, "rb") as stream, open(target, "wb") as out:
        writer, schemas = Writer(out), {}
        for schema, channel, record, message in make_reader(
                stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if schema.name not in schemas:
                schemas[schema.name] = writer.register_msgdef(schema.name, schema.data.decode())
            change(channel.topic, message)
            writer.write_message(channel.topic, schemas[schema.name], message, log_time=record.log_time,
                                 publish_time=record.publish_time)
        writer.finish()


def test_a_camera_frame_given_as_the_body_is_refused_with_the_fix(tmp_path, capsys):
    from rsmp_jax.data.mcap_io import matrix_from_quaternion, quaternion_from_matrix

    write_episode(str(tmp_path / "rec.mcap"), small_episode())

    def optical(topic, message):  # the pose of the camera's optical frame (z forward) in place of the body's
        if topic == "/tf":
            r = message.transforms[0].transform.rotation
            q = quaternion_from_matrix(matrix_from_quaternion([r.x, r.y, r.z, r.w]) @ frames.OPTICAL_TO_BODY_ROTATION)
            r.x, r.y, r.z, r.w = map(float, q)

    rewrite(tmp_path / "rec.mcap", tmp_path / "optical.mcap", optical)
    assert main(["accumulate", str(tmp_path / "optical.mcap"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "z axis 90 degrees from vertical" in err and "optical frame" in err and "--body-frame" in err
    assert not (tmp_path / "out" / "maps.npz").exists()


def test_a_yaw_off_by_90_degrees_is_warned_with_the_likely_fix(tmp_path, capsys):
    from rsmp_jax.data.recording import heading_warning

    forward = small_episode().poses
    assert heading_warning(forward) is None
    sideways = forward + [0.0, 0.0, np.pi / 2]  # the same moves, the yaw turned a quarter
    import re
    assert re.match(r"in 2 of 2 moves the body heads -[78]\d degrees", heading_warning(sideways))  # -90, -69
    assert re.match(r"in 2 of 2 moves the body heads -1[67]\d degrees", heading_warning(forward * [1, 1, 0] + [0, 0, np.pi]))
    import dataclasses
    write_episode(str(tmp_path / "rec.mcap"), dataclasses.replace(small_episode(), poses=sideways))
    assert main(["accumulate", str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "rsmp: warning:" in err and "--pose-topic" in err
