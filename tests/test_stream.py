"""The streaming predictor (rsmp_jax.eval.stream) against the whole-episode accumulator, and its example."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from rsmp_jax.cli import main
from rsmp_jax.data.map_mcap import grid_origin
from rsmp_jax.data.mcap_io import write_episode
from rsmp_jax.errors import UserError
from rsmp_jax.mapping import MapConfig
from rsmp_jax.mapping.episodes import accumulate
from test_mapping_recording import small_episode


def test_stream_equals_the_episode_accumulator_and_the_model_frame_by_frame(tmp_path):
    from rsmp_jax.eval.stream import open_stream

    run = str(tmp_path / "run")  # no_prediction: the prediction is the input, so it checks the model call too
    assert main(["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", run]) == 0
    episode = small_episode()
    stream = open_stream(run)  # the example's too: one compilation
    expected, expected_observed = accumulate(episode, MapConfig())
    state = stream.init(episode.poses[0], episode.cam_to_body)
    for t in range(episode.steps):
        frame = {"depth": episode.depth[t], "semantic": episode.semantic[t], "intrinsics": episode.intrinsics,
                 "pose": episode.poses[t]}
        state, out = stream.step(state, frame)
        np.testing.assert_allclose(out["map"], expected[t], atol=1e-4)  # canvases of 1024 and 128 cells
        np.testing.assert_array_equal(out["observed"], expected_observed[t])
        np.testing.assert_allclose(out["probabilities"], np.maximum(expected[t], 1e-6)
                                   / np.maximum(expected[t], 1e-6).sum(-1, keepdims=True), atol=1e-4)
        np.testing.assert_array_equal(out["prediction"], np.asarray(out["probabilities"]).argmax(-1))
        np.testing.assert_allclose(out["origin"], grid_origin(episode.poses[t], (64, 64), 0.1))
    far = dict(frame, pose=episode.poses[0] + [50.0, 0, 0])  # 1024 cells of 0.1 m reach 51.2 - 4 = 47.2 m
    with pytest.raises(UserError, match="beyond the canvas's reach of 47.2 m"):
        stream.step(state, far)

    spec = importlib.util.spec_from_file_location("stream_recording", Path("examples/stream_recording.py"))
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    write_episode(str(tmp_path / "rec.mcap"), episode)
    latencies = example.run(str(tmp_path / "rec.mcap"), run, str(tmp_path / "last.png"))
    assert len(latencies) == episode.steps and (tmp_path / "last.png").read_bytes()[:4] == b"\x89PNG"
