import numpy as np
import pytest

from rsmp_jax import classes, frames


def test_classes_are_the_27_of_design():
    assert classes.NUM_CLASSES == 27
    assert classes.NAMES[17] == "free_space" and classes.NAMES[15] == "structure"
    assert len({tuple(c) for c in classes.COLORS}) == 27  # distinct colours


def test_colorize_rejects_out_of_range_labels():
    with pytest.raises(ValueError, match="outside"):
        classes.colorize(np.array([[0, 27]]))


def test_camera_optical_axis_points_forward_and_down_with_pitch():
    t = frames.camera_to_body(1.25, pitch=np.deg2rad(30))
    forward = t[:3, :3] @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(forward, [np.cos(np.deg2rad(30)), 0.0, -np.sin(np.deg2rad(30))], atol=1e-12)
    right = t[:3, :3] @ np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(right, [0.0, -1.0, 0.0], atol=1e-12)
    assert t[2, 3] == 1.25


def test_world_body_round_trip_and_ego_cells():
    rng = np.random.default_rng(0)
    pose = np.array([3.0, -1.0, 0.7])
    pts = rng.normal(size=(10, 2))
    np.testing.assert_allclose(frames.world_to_body_2d(pose, frames.body_to_world_2d(pose, pts)), pts, atol=1e-12)
    cells = frames.body_to_ego_cell(np.array([[1.0, 0.5]]), (64, 64), 0.1)
    np.testing.assert_allclose(cells, [[22.0, 27.0]])  # 1 m ahead = 10 rows up; 0.5 m left = 5 cols left
    np.testing.assert_allclose(frames.ego_cell_to_body(cells, (64, 64), 0.1), [[1.0, 0.5]])
