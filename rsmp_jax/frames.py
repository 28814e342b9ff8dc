"""Coordinate frames and units shared by the simulator, the mapper and the navigation code.

All lengths are metres, all angles radians. See docs/conventions.md for pictures in words.

- World: x, y on the floor plane, z up (right-handed). A scene map `labels[r, c]` at resolution
  `res` covers the square x in [c*res, (c+1)*res), y in [r*res, (r+1)*res) (so row = y / res).
- Body (ROS REP 103): x forward, y left, z up; origin on the floor below the camera.
  A 2D agent pose is (x, y, yaw) in the world, yaw measured from world +x towards world +y.
- Camera optical frame (ROS): z forward, x right, y down. `camera_to_body(height, pitch)` is the
  4x4 transform taking optical-frame points to body-frame points; pitch > 0 tilts the camera down.
- Egocentric map: (H, W) cells of `res` metres, the agent in cell (H // 2, W // 2) facing "up"
  (towards row 0), its left towards column 0. A body point (x_b, y_b) lies in the cell
  r = H // 2 - x_b / res, c = W // 2 - y_b / res (rounded to the nearest integer).
"""

import numpy as np

# Columns are the optical axes (x right, y down, z forward) written in the body frame.
OPTICAL_TO_BODY_ROTATION = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def intrinsics_from_hfov(width: int, height: int, hfov: float) -> np.ndarray:
    """Pinhole K (3, 3) for square pixels, principal point at the image centre; hfov in radians."""
    fx = (width / 2.0) / np.tan(hfov / 2.0)
    return np.array([[fx, 0.0, width / 2.0], [0.0, fx, height / 2.0], [0.0, 0.0, 1.0]])


def camera_to_body(height: float, pitch: float = 0.0) -> np.ndarray:
    """4x4 optical-frame -> body-frame transform of a camera `height` m above the floor, tilted
    down by `pitch` rad (a rotation about the body y axis)."""
    c, s = np.cos(pitch), np.sin(pitch)
    tilt = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    transform = np.eye(4)
    transform[:3, :3] = tilt @ OPTICAL_TO_BODY_ROTATION
    transform[:3, 3] = (0.0, 0.0, height)
    return transform


def body_to_world_2d(pose: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """pose (3,) = (x, y, yaw); points_b (..., 2) body (x, y) -> (..., 2) world (x, y)."""
    x, y, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    px, py = points_b[..., 0], points_b[..., 1]
    return np.stack([x + c * px - s * py, y + s * px + c * py], axis=-1)


def world_to_body_2d(pose: np.ndarray, points_w: np.ndarray) -> np.ndarray:
    """Inverse of `body_to_world_2d`: (..., 2) world (x, y) -> (..., 2) body (x, y)."""
    x, y, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = points_w[..., 0] - x, points_w[..., 1] - y
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def body_to_ego_cell(points_b: np.ndarray, shape: tuple, res: float) -> np.ndarray:
    """(..., 2) body (x, y) in metres -> (..., 2) fractional egocentric (row, col)."""
    h, w = shape
    return np.stack([h // 2 - points_b[..., 0] / res, w // 2 - points_b[..., 1] / res], axis=-1)


def ego_cell_to_body(cells: np.ndarray, shape: tuple, res: float) -> np.ndarray:
    """(..., 2) egocentric (row, col) -> (..., 2) body (x, y) of the cell centres, metres."""
    h, w = shape
    return np.stack([(h // 2 - cells[..., 0]) * res, (w // 2 - cells[..., 1]) * res], axis=-1)
