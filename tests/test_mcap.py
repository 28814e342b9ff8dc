"""MCAP recording: round trip through the reader, both pose encodings, and bad files rejected."""

import numpy as np
import pytest

from rsmp_jax.data.mcap_io import Topics, iter_frames, msgdef, read_episode, schema_name, write_episode
from rsmp_jax.errors import UserError
from rsmp_jax.frames import camera_to_body, intrinsics_from_hfov
from rsmp_jax.sim.episode import Episode


@pytest.fixture(scope="module")
def episode():
    rng = np.random.default_rng(3)
    t, h, w = 4, 6, 8
    depth = rng.uniform(0.5, 9.0, (t, h, w)).astype(np.float32)
    depth[0, 0, :3] = 0.0  # no return
    return Episode(rgb=rng.integers(0, 256, (t, h, w, 3), dtype=np.uint8), depth=depth,
                   semantic=rng.integers(0, 27, (t, h, w), dtype=np.uint8),
                   intrinsics=intrinsics_from_hfov(w, h, np.pi / 2), cam_to_body=camera_to_body(1.25, 0.2),
                   poses=np.c_[rng.uniform(0, 5, (t, 2)), rng.uniform(-3, 3, t)],
                   stamps=np.arange(t, dtype=np.int64) * 500_000_000 + 1_250_000_000, scene_seed=1000004, episode_seed=77)


@pytest.mark.parametrize("pose_message", ["tf", "pose_stamped"])
def test_round_trip(tmp_path, episode, pose_message):
    path = str(tmp_path / "ep.mcap")
    write_episode(path, episode, pose_message=pose_message)
    back = read_episode(path)
    for name in ("rgb", "depth", "semantic", "intrinsics"):
        assert np.array_equal(getattr(back, name), getattr(episode, name)), name
    assert np.allclose(back.cam_to_body, episode.cam_to_body, atol=1e-12)
    assert np.allclose(back.poses, episode.poses, atol=1e-12)
    assert np.array_equal(back.stamps, episode.stamps - episode.stamps[0])
    assert (back.scene_seed, back.episode_seed) == (1000004, 77)
    stamps = [f["stamp"] for f in iter_frames(path)]
    assert stamps == sorted(stamps) and stamps[0] == episode.stamps[0]


def test_custom_topic_names(tmp_path, episode):
    topics = Topics(rgb="/rgb", depth="/d", semantic="/seg", camera_info="/info", pose="/odom_tf",
                    world_frame="odom", body_frame="base")
    path = str(tmp_path / "ep.mcap")
    write_episode(path, episode, topics)
    assert np.array_equal(read_episode(path, topics).depth, episode.depth)
    with pytest.raises(UserError, match=r"ep.mcap: missing topic .*/camera/color/image_raw"):
        read_episode(path)


def test_corrupt_and_truncated_files_are_rejected(tmp_path, episode):
    path = tmp_path / "ep.mcap"
    write_episode(str(path), episode)
    data = path.read_bytes()
    cases = {"short.mcap": data[: len(data) // 2], "junk.mcap": b"not an mcap file at all" * 10,
             "flipped.mcap": data[:200] + bytes(b ^ 0xFF for b in data[200:400]) + data[400:]}
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(UserError, match=name):
            read_episode(str(tmp_path / name))
    with pytest.raises(UserError, match="no such file"):
        read_episode(str(tmp_path / "absent.mcap"))


def _write_raw(path, image_size, info_size, encoding, rgb_delay_ns=0):
    """A one-frame file whose semantic image and CameraInfo are built by hand."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as stream:
        writer = Writer(stream)
        sch = {n: writer.register_msgdef(schema_name(n), msgdef(n))
               for n in ("sensor_msgs/Image", "sensor_msgs/CameraInfo", "tf2_msgs/TFMessage")}
        header = {"stamp": {"sec": 0, "nanosec": 5}, "frame_id": "camera_optical_frame"}
        w, h = image_size
        iw, ih = info_size
        bpp = {"mono8": 1, "rgb8": 3, "32FC1": 4}
        def image(enc, delay=0):
            stamp = {"sec": 0, "nanosec": 5 + delay}
            return {"header": {**header, "stamp": stamp}, "height": h, "width": w, "encoding": enc, "is_bigendian": 0,
                    "step": w * bpp[enc], "data": bytes(h * w * bpp[enc])}
        ident = {"translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
        tf = lambda parent, child: {"transforms": [{"header": {**header, "frame_id": parent},  # noqa: E731
                                                    "child_frame_id": child, "transform": ident}]}
        writer.write_message("/tf_static", sch["tf2_msgs/TFMessage"], tf("base_link", "camera_optical_frame"), 0, 0)
        writer.write_message("/tf", sch["tf2_msgs/TFMessage"], tf("map", "base_link"), 5, 5)
        writer.write_message("/camera/camera_info", sch["sensor_msgs/CameraInfo"], {
            "header": header, "height": ih, "width": iw, "distortion_model": "plumb_bob", "d": [],
            "k": [4.0, 0, 2, 0, 4.0, 2, 0, 0, 1], "r": [1.0, 0, 0, 0, 1, 0, 0, 0, 1], "p": [0.0] * 12,
            "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}, 5, 5)
        writer.write_message("/camera/color/image_raw", sch["sensor_msgs/Image"], image("rgb8", rgb_delay_ns), 5, 5)
        writer.write_message("/camera/depth/image_raw", sch["sensor_msgs/Image"], image("32FC1"), 5, 5)
        writer.write_message("/camera/semantic/image_raw", sch["sensor_msgs/Image"], image(encoding), 5, 5)
        writer.finish()


def test_images_must_match_camera_info(tmp_path):
    good = tmp_path / "good.mcap"
    _write_raw(str(good), (4, 4), (4, 4), "mono8")
    assert read_episode(str(good)).semantic.shape == (1, 4, 4)
    size = tmp_path / "size.mcap"
    _write_raw(str(size), (4, 4), (6, 4), "mono8")
    with pytest.raises(UserError, match=r"size.mcap: .*4x4 but CameraInfo says 6x4"):
        read_episode(str(size))
    encoding = tmp_path / "encoding.mcap"
    _write_raw(str(encoding), (4, 4), (4, 4), "rgb8")
    with pytest.raises(UserError, match=r"encoding.mcap: topic /camera/semantic/image_raw .*encoding 'rgb8'"):
        read_episode(str(encoding))


def test_frames_pair_messages_within_the_skew(tmp_path):
    near, far = tmp_path / "near.mcap", tmp_path / "far.mcap"
    _write_raw(str(near), (4, 4), (4, 4), "mono8", rgb_delay_ns=3_000_000)
    assert read_episode(str(near)).stamps.tolist() == [0]
    _write_raw(str(far), (4, 4), (4, 4), "mono8", rgb_delay_ns=50_000_000)
    with pytest.raises(UserError, match=r"far.mcap: depth message 0 \(stamp \d+ ns\) has no message on /camera/color/image_raw within 10 ms"):
        read_episode(str(far))
    assert read_episode(str(far), max_skew_s=0.1).rgb.shape == (1, 4, 4, 3)
