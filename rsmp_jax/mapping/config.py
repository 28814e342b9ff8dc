"""The mapping configuration: one frozen, hashable record (a static argument of the jitted code).

Every length is metres. The defaults are the project's (docs/mapping.md explains each choice);
experiments/datasets.py overrides them per protocol with plain dicts (`MapConfig(**overrides)`).

| field | default | meaning |
|---|---|---|
| map_size | 64 | egocentric map is map_size x map_size cells, agent in (H//2, W//2) |
| resolution | 0.1 | metres per cell |
| depth_min, depth_max | 0.1, 4.0 | z-depth range kept (m); outside, and non-finite or <= 0, = no return |
| height_min, height_max | -0.2, 1.8 | body-frame z band kept (m): keeps floor returns (the only evidence of free space) and drops the ceiling |
| epsilon | 0.01 | added to each cell's label frequencies before normalising |
| canvas_size | 128 | side of the common frame (cells) the steps are registered into, centred on the first pose; evidence farther than canvas_size * resolution / 2 from the first pose is lost, so it must exceed the episode's travel + depth_max (10 steps move at most 2.25 m; 2.25 + 4 < 6.4 m) |
| observed_threshold | 0.5 | an egocentric cell is "observed" when its interpolated seen-weight reaches this |
| max_canvas_size | 1024 | cap on canvas_size, also when `episodes.accumulate` enlarges the canvas to a trajectory (memory grows with its square: 1024^2 x 27 float32 = 113 MB); a pose beyond it is refused (UserError) |
"""

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class MapConfig:
    map_size: int = 64
    resolution: float = 0.1
    depth_min: float = 0.1
    depth_max: float = 4.0
    height_min: float = -0.2
    height_max: float = 1.8
    epsilon: float = 0.01
    canvas_size: int = 128
    observed_threshold: float = 0.5
    max_canvas_size: int = 1024

    def __post_init__(self):
        if self.map_size < 2 or self.canvas_size < 2 or self.resolution <= 0:
            raise ValueError(f"MapConfig: map_size, canvas_size >= 2 and resolution > 0 required: {self}")
        if self.canvas_size > self.max_canvas_size:
            raise ValueError(f"MapConfig: canvas_size {self.canvas_size} exceeds max_canvas_size "
                             f"{self.max_canvas_size}")
        if not (0 <= self.depth_min < self.depth_max) or not self.height_min < self.height_max:
            raise ValueError(f"MapConfig: need 0 <= depth_min < depth_max and height_min < height_max: {self}")
        if self.epsilon <= 0:
            raise ValueError(f"MapConfig: epsilon must be > 0, got {self.epsilon}")

    @property
    def map_shape(self) -> tuple:
        return (self.map_size, self.map_size)

    @property
    def canvas_shape(self) -> tuple:
        return (self.canvas_size, self.canvas_size)

    @property
    def window_size(self) -> int:
        """Side of the canvas window a step touches: holds the map turned any way (sqrt 2 x map_size)
        plus the interpolation margin, a multiple of 16, at most the canvas."""
        return min(self.canvas_size, 16 * math.ceil((math.sqrt(2) * self.map_size + 4) / 16))
