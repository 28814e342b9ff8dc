"""The navigation building: one straight corridor, rooms off both sides, two aisles a room.

Geometry is plain data in world metres (frames.py: x, y on the floor, yaw from +x to +y). The
corridor runs along +x; each room hangs off its south (side = -1) or north (side = +1) wall
through a door. Inside a room, aisle "A" runs from the door straight into the room along one
side wall, aisle "B" runs along the far wall, meeting A in an L (the paper's Figure 5); the rest
of the room is furniture. Every walkable strip has a centre line (a `Lane`), which the side
labels (SRM) and the controller refer to.

    building = make_building(config)          # config: experiments/nav.py BUILDING-like dict
    scene = to_scene(building)                # a rsmp_jax.sim Scene; render with palette(building, PALETTE)

`rasterise` returns the cell rasters of a `rsmp_jax.sim.scene.Scene` (labels uint8 class ids,
heights / bottoms float32 metres, material / floor_material int32 ids into `MATERIALS`, and the
resolution m); `to_scene` wraps them as a Scene for the project's renderer and `palette` appends
the building's appearances to the renderer's palette.
`variant(config, seed)` draws an unseen building: room order, sizes, door sides, furniture,
and the appearance seed handed to the renderer (textures, lighting).
"""

from dataclasses import dataclass

import numpy as np

from rsmp_jax import classes
from rsmp_jax.errors import UserError

CEILING = 2.6          # walls reach the ceiling, so rays never pass over them
DOOR_HEIGHT = 2.1      # door openings have a lintel from here to the ceiling
ROBOT_HEIGHT = 1.2     # solids whose bottom is above this do not block the robot
# The building's own appearances, appended to the renderer's palette (rsmp_jax.sim.materials):
# (name, colour, second colour, texture pattern, pattern period m). Variants jitter the colours.
MATERIAL_ROWS = (
    ("corridor_floor", (196, 196, 190), (150, 150, 146), "tiles", 0.40),
    ("corridor_wall", (214, 210, 196), (200, 196, 182), "noise", 0.08),
    ("door_frame", (236, 232, 224), (212, 206, 198), "plain", 1.00),
    ("door_leaf", (140, 92, 52), (112, 72, 40), "panels", 0.40),
    ("picture", (185, 65, 60), (60, 70, 170), "checker", 0.15),
    ("end_wall_west", (205, 200, 188), (120, 170, 215), "window", 1.00),
    ("end_wall_east", (150, 62, 42), (105, 45, 30), "brick", 0.25),
    ("room1_floor", (150, 108, 68), (118, 82, 50), "planks", 0.18),
    ("room1_wall", (170, 190, 210), (160, 180, 200), "noise", 0.08),
    ("room2_floor", (125, 120, 145), (100, 96, 120), "noise", 0.04),
    ("room2_wall", (225, 210, 160), (212, 198, 150), "noise", 0.08),
    ("room3_floor", (95, 70, 50), (75, 55, 40), "planks", 0.15),
    ("room3_wall", (185, 205, 170), (175, 195, 160), "noise", 0.08),
    ("room4_floor", (214, 214, 208), (140, 140, 140), "tiles", 0.30),
    ("room4_wall", (230, 200, 190), (215, 185, 175), "noise", 0.08),
    ("wood", (165, 115, 65), (140, 95, 52), "planks", 0.10),
    ("fabric", (60, 85, 150), (50, 70, 125), "noise", 0.03),
    ("metal", (172, 176, 182), (150, 154, 160), "stripes_z", 0.05),
    ("white_laminate", (238, 238, 238), (222, 222, 222), "plain", 1.00),
    ("plant_leaves", (55, 125, 50), (30, 80, 30), "noise", 0.04),
    ("screen", (22, 22, 28), (40, 40, 50), "plain", 1.00),
)
MATERIALS = tuple(row[0] for row in MATERIAL_ROWS)
MATERIAL_ID = {name: i for i, name in enumerate(MATERIALS)}  # ids relative to the appended rows
# Furniture of each room style: (class name, height m, material); pieces are laid along the aisles.
STYLES = {
    "office": (("table", 0.75, "wood"), ("cabinet", 1.6, "white_laminate"), ("chair", 0.9, "fabric")),
    "bedroom": (("bed", 0.6, "fabric"), ("chest_of_drawers", 1.0, "wood"), ("plant", 1.2, "plant_leaves")),
    "living": (("sofa", 0.8, "fabric"), ("tv_monitor", 1.2, "screen"), ("table", 0.5, "wood")),
    "kitchen": (("counter", 0.9, "white_laminate"), ("appliances", 1.8, "metal"), ("stool", 0.7, "wood")),
}


@dataclass(frozen=True)
class Lane:
    """A walkable strip: centre line from `start` to `end` (world xy, m), `half_width` m either side."""
    name: str
    start: tuple
    end: tuple
    half_width: float

    def direction(self) -> np.ndarray:
        d = np.subtract(self.end, self.start)
        return d / np.linalg.norm(d)

    def length(self) -> float:
        return float(np.linalg.norm(np.subtract(self.end, self.start)))

    def rect(self) -> tuple:
        """Axis-aligned (x0, y0, x1, y1) of the strip (lanes are axis-aligned)."""
        (x0, y0), (x1, y1) = self.start, self.end
        h = self.half_width
        if abs(y1 - y0) < 1e-9:
            return (min(x0, x1), y0 - h, max(x0, x1), y0 + h)
        return (x0 - h, min(y0, y1), x0 + h, max(y0, y1))


@dataclass(frozen=True)
class Room:
    """Room `index` (1-based). `interior` (x0, y0, x1, y1) inside the walls; the door is centred at
    (door_x, door_y) in the corridor wall; `aisle_a` runs from the door line to the far wall,
    `aisle_b` along the far wall from the corner (at `aisle_a.end`) to the other side wall."""
    index: int
    side: int
    interior: tuple
    door_x: float
    door_y: float
    aisle_a: Lane
    aisle_b: Lane
    style: str
    furniture: tuple  # ((x0, y0, x1, y1), class id, height m, material id) per piece


@dataclass(frozen=True)
class Building:
    size: tuple            # (width x, height y) of the map, m
    corridor: Lane         # centre line along +x
    rooms: tuple           # Room per index 1..n, in index order
    wall: float            # wall thickness, m
    door_width: float
    resolution: float      # m per raster cell
    appearance_seed: int   # colour variant of the materials, for the renderer
    lighting: float        # the renderer's light level (1 = normal)
    pictures: tuple        # ((x0, y0, x1, y1), material id) wall sections decorated as pictures

    def room(self, index: int) -> Room:
        return self.rooms[index - 1]


def _room(index, spec, corridor_y0, corridor_y1, cfg, rng) -> Room:
    side, x0, width, depth = int(spec["side"]), float(spec["x"]), float(spec["width"]), float(spec["depth"])
    wall, aw = cfg["wall"], cfg["aisle_width"]
    door_on_west = bool(spec.get("door_west", True))
    if side < 0:
        y_near, y_far = corridor_y0 - wall, corridor_y0 - wall - depth
    else:
        y_near, y_far = corridor_y1 + wall, corridor_y1 + wall + depth
    interior = (x0, min(y_near, y_far), x0 + width, max(y_near, y_far))
    door_x = x0 + aw / 2 if door_on_west else x0 + width - aw / 2
    door_y = corridor_y0 - wall / 2 if side < 0 else corridor_y1 + wall / 2
    far_inner = y_far + aw / 2 if side < 0 else y_far - aw / 2  # centre line of aisle B
    # aisle A's centre line is the door axis, from the corridor centre line to the corner with B
    a = Lane(f"R{index}A", (door_x, (corridor_y0 + corridor_y1) / 2), (door_x, far_inner), aw / 2)
    b_end_x = x0 + width - 0.3 if door_on_west else x0 + 0.3
    b = Lane(f"R{index}B", (door_x, far_inner), (b_end_x, far_inner), aw / 2)
    furniture = _furnish(interior, a, b, side, door_on_west, spec["style"], cfg, rng)
    return Room(index, side, interior, door_x, door_y, a, b, spec["style"], furniture)


def _furnish(interior, a: Lane, b: Lane, side, door_on_west, style, cfg, rng) -> tuple:
    """Pieces filling the room outside the aisles, a clearance away from them, in a row along A
    and a row along B, so the aisle edges are lined with furniture like a real room."""
    if style not in STYLES:
        raise UserError(f"building config: unknown room style {style!r} (known: {sorted(STYLES)})")
    clear = cfg["clearance"]
    ax0, ay0, ax1, ay1 = a.rect()
    bx0, by0, bx1, by1 = b.rect()
    x0, y0, x1, y1 = interior
    # free block: interior minus aisle A's column and aisle B's row
    fx0, fx1 = (ax1 + clear, x1) if door_on_west else (x0, ax0 - clear)
    fy0, fy1 = (by1 + clear, y1 - 0.15) if side < 0 else (y0 + 0.15, by0 - clear)  # keep the door leaf clear
    kinds = STYLES[style]
    pieces = []

    def row(lo, hi, across, along_x):
        n = max(2, int(round((hi - lo) / 1.4)))
        edges = np.linspace(lo, hi, n + 1)
        start = int(rng.integers(len(kinds)))
        for k in range(n):
            cls, height, mat = kinds[(start + k) % len(kinds)]
            span = (edges[k] + 0.05, edges[k + 1] - 0.05)
            rect = (span[0], across[0], span[1], across[1]) if along_x else (across[0], span[0], across[1], span[1])
            pieces.append((rect, classes.ID[cls], height, MATERIAL_ID[mat]))

    depth_a = min(fx1 - fx0, float(rng.uniform(0.6, 1.0)))
    row(fy0, fy1, (fx0, fx0 + depth_a) if door_on_west else (fx1 - depth_a, fx1), along_x=False)
    depth_b = min(fy1 - fy0, float(rng.uniform(0.6, 1.0)))
    row(fx0, fx1, (fy0, fy0 + depth_b) if side < 0 else (fy1 - depth_b, fy1), along_x=True)
    return tuple(pieces)


def make_building(cfg: dict) -> Building:
    """BUILDING config (experiments/nav.py) -> Building."""
    for key in ("corridor_length", "corridor_width", "wall", "door_width", "aisle_width", "rooms", "resolution"):
        if key not in cfg:
            raise UserError(f"building config: missing {key!r}")
    rng = np.random.default_rng(int(cfg.get("furniture_seed", 0)))
    margin = 0.5
    length, cw, wall = float(cfg["corridor_length"]), float(cfg["corridor_width"]), float(cfg["wall"])
    depth_s = max([r["depth"] for r in cfg["rooms"] if r["side"] < 0] + [0.0])
    depth_n = max([r["depth"] for r in cfg["rooms"] if r["side"] > 0] + [0.0])
    cy0 = margin + 2 * wall + depth_s
    cy1 = cy0 + cw
    corridor = Lane("C", (margin + wall, (cy0 + cy1) / 2), (margin + wall + length, (cy0 + cy1) / 2), cw / 2)
    rooms = tuple(_room(i + 1, spec, cy0, cy1, cfg, rng) for i, spec in enumerate(cfg["rooms"]))
    for room in rooms:
        x0, _, x1, _ = room.interior
        if x0 < corridor.start[0] or x1 > corridor.end[0]:
            raise UserError(f"building config: room {room.index} extends past the corridor ends")
    pictures = tuple(
        ((x - 0.4, cy1, x + 0.4, cy1 + wall) if north else (x - 0.4, cy0 - wall, x + 0.4, cy0), MATERIAL_ID["picture"])
        for x, north in cfg.get("pictures", ()))
    size = (length + 2 * (margin + wall), cy1 + 2 * wall + depth_n + margin)
    return Building(size, corridor, rooms, wall, float(cfg["door_width"]), float(cfg["resolution"]),
                    int(cfg.get("appearance_seed", 0)), float(cfg.get("lighting", 1.0)), pictures)


def lanes(building: Building) -> tuple:
    """All walkable lanes: the corridor, then A and B of each room."""
    return (building.corridor,) + tuple(lane for r in building.rooms for lane in (r.aisle_a, r.aisle_b))


def rasterise(building: Building) -> dict:
    """Building -> {"labels", "heights", "bottoms", "material", "floor_material"} (Hs, Ws) rasters
    (material ids relative to MATERIAL_ROWS) and "resolution"; see the module docstring."""
    res = building.resolution
    w, h = int(np.ceil(building.size[0] / res)), int(np.ceil(building.size[1] / res))
    grid = {"labels": np.full((h, w), classes.VOID, np.uint8), "heights": np.zeros((h, w), np.float32),
            "bottoms": np.zeros((h, w), np.float32), "material": np.zeros((h, w), np.int32),
            "floor_material": np.zeros((h, w), np.int32)}
    xs, ys = (np.arange(w) + 0.5) * res, (np.arange(h) + 0.5) * res

    def fill(rect, label, material, top=0.0, bottom=0.0, floor=None):
        x0, y0, x1, y1 = rect
        m = ((ys >= y0) & (ys < y1))[:, None] & ((xs >= x0) & (xs < x1))[None, :]
        grid["labels"][m], grid["heights"][m], grid["bottoms"][m] = label, top, bottom
        grid["material"][m] = MATERIAL_ID[material]
        if floor is not None:
            grid["floor_material"][m] = MATERIAL_ID[floor]

    wall, half, jamb = building.wall, building.door_width / 2, 0.1
    cx0, cy0, cx1, cy1 = building.corridor.rect()
    outer = (cx0 - wall, cy0 - wall, cx1 + wall, cy1 + wall)
    fill(outer, classes.STRUCTURE, "corridor_wall", CEILING)
    for room in building.rooms:
        x0, y0, x1, y1 = room.interior
        fill((x0 - wall, y0 - wall, x1 + wall, y1 + wall), classes.STRUCTURE, f"room{_look(room)}_wall", CEILING)
    # the corridor face of shared walls (half their thickness) looks like the corridor
    fill((cx0 - wall, cy0 - wall / 2, cx1 + wall, cy1 + wall / 2), classes.STRUCTURE, "corridor_wall", CEILING)
    fill((cx0 - wall, cy0, cx0, cy1), classes.STRUCTURE, "end_wall_west", CEILING)
    fill((cx1, cy0, cx1 + wall, cy1), classes.STRUCTURE, "end_wall_east", CEILING)
    for (x0, y0, x1, y1), _ in building.pictures:  # a frame on the wall's corridor face, 0.9-1.7 m
        y0, y1 = (y0, y0 + res) if y0 >= cy1 else (y1 - res, y1)
        fill((x0, y0, x1, y1), classes.ID["picture"], "picture", 1.7, 0.9)
    fill((cx0, cy0, cx1, cy1), classes.FREE_SPACE, "corridor_floor", floor="corridor_floor")
    for room in building.rooms:
        look = _look(room)
        fill(room.interior, classes.FREE_SPACE, f"room{look}_floor", floor=f"room{look}_floor")
        wy0, wy1 = room.door_y - wall / 2, room.door_y + wall / 2
        fill((room.door_x - half - jamb, wy0, room.door_x + half + jamb, wy1), classes.DOOR, "door_frame", CEILING)
        fill((room.door_x - half, wy0, room.door_x + half, wy1), classes.DOOR, "door_frame", CEILING, DOOR_HEIGHT,
             floor=f"room{look}_floor")
        # the open door leaf, flat against the inner face of the wall beside the opening
        inner = wy1 if room.side > 0 else wy0
        leaf_y = (inner, inner + 0.06) if room.side > 0 else (inner - 0.06, inner)
        west = room.aisle_b.end[0] < room.door_x
        lx = (room.door_x - half - building.door_width, room.door_x - half) if west else \
            (room.door_x + half, room.door_x + half + building.door_width)
        fill((lx[0], leaf_y[0], lx[1], leaf_y[1]), classes.DOOR, "door_leaf", DOOR_HEIGHT)
        for rect, cls, height, mat in room.furniture:
            fill(rect, cls, MATERIALS[mat], height)
    grid["resolution"] = res
    return grid


def _look(room: Room) -> int:
    return (room.index - 1) % 4 + 1


def palette(building: Building, base: dict) -> dict:
    """The renderer's palette `base` with MATERIAL_ROWS appended; colours jittered by the
    building's appearance seed (seed 0: the colours as listed)."""
    from rsmp_jax.sim.materials import make_palette

    rows = make_palette(MATERIAL_ROWS)
    if building.appearance_seed:
        rng = np.random.default_rng(building.appearance_seed)
        gain = rng.uniform(0.8, 1.2, (len(MATERIAL_ROWS), 3)).astype(np.float32)
        rows = dict(rows, color=np.clip(rows["color"] * gain, 0, 255), color2=np.clip(rows["color2"] * gain, 0, 255))
    return {k: np.concatenate([base[k], rows[k]]) for k in base}


def to_scene(building: Building):
    """Building -> rsmp_jax.sim.scene.Scene (material ids offset past the renderer's palette)."""
    from rsmp_jax.sim.materials import PALETTE
    from rsmp_jax.sim.scene import Scene

    grid = rasterise(building)
    offset = len(PALETTE["color"])
    return Scene(labels=grid["labels"], heights=grid["heights"], bottoms=grid["bottoms"],
                 material=grid["material"] + offset, floor_material=grid["floor_material"] + offset,
                 resolution=grid["resolution"], ceiling_height=CEILING)


def occupancy(grid: dict) -> np.ndarray:
    """(Hs, Ws) bool: True where a cell blocks the robot (a solid below ROBOT_HEIGHT, or outside)."""
    solid = (grid["heights"] > 0.05) & (grid["bottoms"] < ROBOT_HEIGHT)
    return solid | (grid["labels"] == classes.VOID)


def variant(cfg: dict, seed: int) -> dict:
    """An unseen building config from `cfg`: room styles shuffled over the rooms, widths and depths
    jittered, door sides flipped at random, new furniture, material colours and light level."""
    rng = np.random.default_rng(seed)
    rooms = [dict(r) for r in cfg["rooms"]]
    styles = [rooms[i]["style"] for i in rng.permutation(len(rooms))]
    out = [dict(spec, style=style,
                depth=float(np.clip(spec["depth"] + rng.uniform(-0.6, 0.6), 3.6, 6.0)),
                width=float(np.clip(spec["width"] + rng.uniform(-0.4, 0.4), 3.2, 4.4)))
           for spec, style in zip(rooms, styles)]
    for _ in range(20):  # door sides at random, keeping doors 1.5 m apart along the corridor
        sides = rng.integers(2, size=len(out)).astype(bool)
        xs = [s["x"] + (cfg["aisle_width"] / 2 if west else s["width"] - cfg["aisle_width"] / 2)
              for s, west in zip(out, sides)]
        if min(abs(a - b) for i, a in enumerate(xs) for b in xs[i + 1:]) > 1.5:
            out = [dict(s, door_west=bool(west)) for s, west in zip(out, sides)]
            break
    return dict(cfg, rooms=out, furniture_seed=int(rng.integers(1 << 30)), appearance_seed=int(rng.integers(1 << 30)),
                lighting=float(rng.uniform(0.75, 1.2)))
