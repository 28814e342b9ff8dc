"""The navigation building: corridor segments (straight, bent in an L, or branching in a T), rooms
off both sides of them, two aisles a room.

Geometry is plain data in world metres (frames.py: x, y on the floor, yaw from +x to +y). The
first corridor segment runs along +x; a later one starts at the far end of an earlier one and
turns left or right (a bend, an L) or leaves from its side (a branch, a T junction). Each room
hangs off the left (side = +1) or right (side = -1) wall of its corridor segment, seen walking
the segment from its start, through a door. Inside a room, aisle "A" runs from the door straight
into the room along one side wall, aisle "B" runs along the far wall, meeting A in an L (the
paper's Figure 5); the rest of the room is furniture. Every walkable strip has a centre line (a
`Lane`), which the side labels (SRM) and the controller refer to; all lanes are axis-aligned.

    building = make_building(config)          # config: experiments/nav.py BUILDING-like dict
    scene = to_scene(building)                # a rsmp_jax.sim Scene; render with palette(building, PALETTE)

Config: corridor_length / corridor_width (the first segment), optionally `corridors`: a list of
segments, the first {"length"}, the others {"length", "parent": index, "joint": "bend" | "branch",
"side": +1 left / -1 right, "at": m along the parent (branch only)}, each with an optional
"width"; rooms {"side", "x" (m along the segment from its start), "width", "depth", "door_west"
(door at the segment-start end of the room), "style", optional "corridor" (segment index, 0),
"look" (which room appearance, default by index)}; pictures (x along, on the left wall[, segment]).
`connections(b)` lists the doors (rooms and branches) and corners (room Ls and bends) the
rotation recognition regions and the topology are made of.

`rasterise` returns the cell rasters of a `rsmp_jax.sim.scene.Scene` (labels uint8 class ids,
heights / bottoms float32 metres, material / floor_material int32 ids into `MATERIALS`, and the
resolution m); `to_scene` wraps them as a Scene for the project's renderer and `palette` appends
the building's appearances to the renderer's palette.
`variant(config, seed)` draws an unseen building: room order, sizes, door sides, furniture,
and the appearance seed handed to the renderer (textures, lighting); `generate(base, seed)` draws a
whole new layout (buildings.py's many-building experiment).
"""

from dataclasses import dataclass

import numpy as np

from rsmp_jax import classes
from rsmp_jax.errors import UserError

CEILING = 2.6          # walls reach the ceiling, so rays never pass over them
DOOR_HEIGHT = 2.1      # door openings have a lintel from here to the ceiling
ROBOT_HEIGHT = 1.2     # solids whose bottom is above this do not block the robot
MARGIN = 0.5           # void around the building, m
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
    # added for generated buildings (rows above keep their ids): more corridor segments and rooms
    ("corridor2_wall", (190, 206, 214), (176, 192, 200), "noise", 0.08),
    ("corridor3_wall", (222, 200, 214), (208, 186, 200), "noise", 0.08),
    ("end_wall_2", (70, 120, 90), (50, 95, 70), "tiles", 0.30),
    ("end_wall_3", (60, 80, 140), (200, 200, 210), "stripes_z", 0.30),
    ("room5_floor", (170, 60, 60), (140, 45, 45), "tiles", 0.25),
    ("room5_wall", (200, 230, 230), (186, 216, 216), "noise", 0.08),
    ("room6_floor", (60, 110, 70), (45, 90, 55), "noise", 0.04),
    ("room6_wall", (240, 228, 200), (226, 214, 186), "stripes_z", 0.20),
    ("room7_floor", (200, 170, 110), (170, 140, 90), "planks", 0.12),
    ("room7_wall", (150, 150, 185), (138, 138, 172), "noise", 0.08),
    ("room8_floor", (80, 90, 120), (60, 70, 100), "tiles", 0.45),
    ("room8_wall", (235, 190, 140), (220, 176, 128), "noise", 0.08),
)
MATERIALS = tuple(row[0] for row in MATERIAL_ROWS)
MATERIAL_ID = {name: i for i, name in enumerate(MATERIALS)}  # ids relative to the appended rows
LOOKS = 8              # room appearances room<k>_floor / room<k>_wall
CORRIDOR_WALLS = ("corridor_wall", "corridor2_wall", "corridor3_wall")
END_WALLS = ("end_wall_east", "end_wall_2", "end_wall_3")
# Furniture of each room style: (class name, height m, material); pieces are laid along the aisles.
STYLES = {
    "office": (("table", 0.75, "wood"), ("cabinet", 1.6, "white_laminate"), ("chair", 0.9, "fabric")),
    "bedroom": (("bed", 0.6, "fabric"), ("chest_of_drawers", 1.0, "wood"), ("plant", 1.2, "plant_leaves")),
    "living": (("sofa", 0.8, "fabric"), ("tv_monitor", 1.2, "screen"), ("table", 0.5, "wood")),
    "kitchen": (("counter", 0.9, "white_laminate"), ("appliances", 1.8, "metal"), ("stool", 0.7, "wood")),
}
_DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # quarter-turn directions: +x, +y, -x, -y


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
class _Frame:
    """A corridor segment's local frame: u along the segment from `origin`, v to its left."""
    origin: tuple
    q: int  # direction index into _DIRS

    def point(self, u, v) -> tuple:
        (dx, dy), (nx, ny) = _DIRS[self.q % 4], _DIRS[(self.q + 1) % 4]
        return (self.origin[0] + u * dx + v * nx, self.origin[1] + u * dy + v * ny)

    def rect(self, u0, v0, u1, v1) -> tuple:
        (ax, ay), (bx, by) = self.point(u0, v0), self.point(u1, v1)
        return (min(ax, bx), min(ay, by), max(ax, bx), max(ay, by))


@dataclass(frozen=True)
class Corridor:
    """A corridor segment: its `lane` (the semantic region of that name), `floor` rect (the lane's
    strip, plus the corner square at a bend), the `joint` to its `parent` segment ("" for the
    first, "bend" at the parent's far end, "branch" from the parent's side at `at` m along it),
    `side` (+1 left / -1 right: the bend's turn or the branch's side of the parent), the walls
    `ends` ((rect, material) at dead ends) and its wall `material`."""
    lane: Lane
    floor: tuple
    parent: int
    joint: str
    side: int
    at: float
    ends: tuple
    material: str


@dataclass(frozen=True)
class Room:
    """Room `index` (1-based) off corridor segment `host`, on its `side`. `interior` (x0, y0, x1, y1)
    inside the walls; the door is centred at (door_x, door_y) in the corridor wall, `door_u` m
    along the host segment; `doorway` is the opening, `frame` the opening with its jambs, `leaf` the
    open door leaf; `aisle_a` runs from the host's centre line to the far wall, `aisle_b` along the
    far wall from the corner (at `aisle_a.end`) to the other side wall; `look` picks room<look>_*."""
    index: int
    side: int
    interior: tuple
    door_x: float
    door_y: float
    aisle_a: Lane
    aisle_b: Lane
    style: str
    furniture: tuple  # ((x0, y0, x1, y1), class id, height m, material id) per piece
    host: int = 0
    door_u: float = 0.0
    doorway: tuple = ()
    frame: tuple = ()
    leaf: tuple = ()
    look: int = 1


@dataclass(frozen=True)
class Building:
    size: tuple            # (width x, height y) of the map, m
    corridors: tuple       # Corridor segments; the first has no parent, each parent comes before its children
    rooms: tuple           # Room per index 1..n, in index order
    wall: float            # wall thickness, m
    door_width: float
    resolution: float      # m per raster cell
    appearance_seed: int   # colour variant of the materials, for the renderer
    lighting: float        # the renderer's light level (1 = normal)
    pictures: tuple        # ((x0, y0, x1, y1), material id) thin frames on the corridor walls' faces

    @property
    def corridor(self) -> Lane:
        """The first corridor segment's lane."""
        return self.corridors[0].lane

    def room(self, index: int) -> Room:
        return self.rooms[index - 1]


@dataclass(frozen=True)
class Door:
    """A side opening of corridor lane `host`, `along` m from its start, on its `side`, into `lane`
    (a room's aisle A or a branch segment), which starts on the host's centre line."""
    host: Lane
    lane: Lane
    side: int
    along: float


def connections(b: Building) -> tuple:
    """-> (doors, corners): the Doors of the rooms (index order) then of the branches; the corners
    (lane a, lane b: a ends where b starts, turning 90 degrees) of the rooms (A -> B) then of the bends."""
    lanes_ = [c.lane for c in b.corridors]
    doors = [Door(lanes_[r.host], r.aisle_a, r.side, r.door_u) for r in b.rooms]
    doors += [Door(lanes_[c.parent], c.lane, c.side, c.at) for c in b.corridors if c.joint == "branch"]
    corners = [(r.aisle_a, r.aisle_b) for r in b.rooms]
    corners += [(lanes_[c.parent], c.lane) for c in b.corridors if c.joint == "bend"]
    return tuple(doors), tuple(corners)


def _furnish(interior, a: Lane, b: Lane, side, door_on_west, style, cfg, rng) -> tuple:
    """Pieces filling the room outside the aisles, a clearance away from them, in a row along A
    and a row along B, so the aisle edges are lined with furniture like a real room. Coordinates
    are the host segment's local (u, v) frame."""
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


def _corridor_specs(cfg) -> list:
    specs = cfg.get("corridors") or [dict(length=cfg["corridor_length"])]
    out = []
    for k, s in enumerate(specs):
        s = dict(s, width=float(s.get("width", cfg["corridor_width"])), length=float(s["length"]))
        if k == 0 and s.get("parent") is not None:
            raise UserError("building config: corridors[0] is the first segment and has no parent")
        if k > 0:
            parent = s.get("parent")
            if not isinstance(parent, int) or not 0 <= parent < k or s.get("joint") not in ("bend", "branch") \
                    or s.get("side") not in (1, -1):
                raise UserError(f"building config: corridors[{k}] needs parent (an earlier index), "
                                f"joint ('bend' or 'branch') and side (+1 or -1), got {s}")
            if s["joint"] == "branch" and not 0 < float(s.get("at", -1)) < out[parent]["length"]:
                raise UserError(f"building config: corridors[{k}].at must lie inside its parent segment")
        out.append(s)
    bends = [s["parent"] for s in out[1:] if s["joint"] == "bend"]
    if len(bends) != len(set(bends)):
        raise UserError("building config: two bends at the end of one segment")
    return out


def _layout(cfg, origin) -> tuple:
    """Corridors, rooms and pictures with the first segment's start at `origin`."""
    rng = np.random.default_rng(int(cfg.get("furniture_seed", 0)))
    wall, aw = float(cfg["wall"]), float(cfg["aisle_width"])
    specs = _corridor_specs(cfg)
    frames, corridors = [], []
    names = ["C"] if len(specs) == 1 else [s.get("name", f"C{k + 1}") for k, s in enumerate(specs)]
    bend_child = {s["parent"]: s for s in specs[1:] if s["joint"] == "bend"}
    for k, s in enumerate(specs):
        hw = s["width"] / 2
        if k == 0:
            f, u_lo, at = _Frame(tuple(origin), 0), 0.0, 0.0
        else:
            pf, ps = frames[s["parent"]], specs[s["parent"]]
            at = ps["length"] if s["joint"] == "bend" else float(s["at"])
            f = _Frame(pf.point(at, 0.0), pf.q + int(s["side"]))
            u_lo = -ps["width"] / 2 if s["joint"] == "bend" else 0.0
        frames.append(f)
        length = s["length"]
        u_hi = length + (bend_child[k]["width"] / 2 if k in bend_child else 0.0)
        ends = []
        if k == 0:
            ends.append((f.rect(-wall, -hw, 0.0, hw), "end_wall_west"))
        if k not in bend_child:
            ends.append((f.rect(length, -hw, length + wall, hw), END_WALLS[k % len(END_WALLS)]))
        lane = Lane(names[k], f.point(0.0, 0.0), f.point(length, 0.0), hw)
        corridors.append(Corridor(lane, f.rect(u_lo, -hw, u_hi, hw), -1 if k == 0 else int(s["parent"]),
                                  "" if k == 0 else s["joint"], 0 if k == 0 else int(s["side"]), at, tuple(ends),
                                  CORRIDOR_WALLS[k % len(CORRIDOR_WALLS)]))
    rooms = []
    half, jamb = float(cfg["door_width"]) / 2, 0.1
    for i, spec in enumerate(cfg["rooms"]):
        host = int(spec.get("corridor", 0))
        if not 0 <= host < len(specs):
            raise UserError(f"building config: room {i + 1}'s corridor {host} does not exist")
        f, hw = frames[host], specs[host]["width"] / 2
        side, x0, width, depth = int(spec["side"]), float(spec["x"]), float(spec["width"]), float(spec["depth"])
        near, far = hw + wall, hw + wall + depth
        door_on_west = bool(spec.get("door_west", True))
        interior = (x0, near, x0 + width, far) if side > 0 else (x0, -far, x0 + width, -near)
        door_u = x0 + aw / 2 if door_on_west else x0 + width - aw / 2
        far_inner = side * (far - aw / 2)  # centre line of aisle B
        # local lanes; aisle A's centre line is the door axis, from the corridor centre line to the corner with B
        a = Lane("", (door_u, 0.0), (door_u, far_inner), aw / 2)
        b_end = x0 + width - 0.3 if door_on_west else x0 + 0.3
        bb = Lane("", (door_u, far_inner), (b_end, far_inner), aw / 2)
        pieces = _furnish(interior, a, bb, side, door_on_west, spec["style"], cfg, rng)
        world = lambda lane, name: Lane(name, f.point(*lane.start), f.point(*lane.end), lane.half_width)
        wy = (hw, hw + wall) if side > 0 else (-hw - wall, -hw)
        leaf_v = (near, near + 0.06) if side > 0 else (-near - 0.06, -near)
        leaf_u = (door_u + half, door_u + half + 2 * half) if door_on_west else (door_u - half - 2 * half, door_u - half)
        dx, dy = f.point(door_u, side * (hw + wall / 2))
        rooms.append(Room(i + 1, side, f.rect(*interior), dx, dy, world(a, f"R{i + 1}A"), world(bb, f"R{i + 1}B"),
                          spec["style"], tuple((f.rect(*rect), c, h, m) for rect, c, h, m in pieces), host, door_u,
                          f.rect(door_u - half, wy[0], door_u + half, wy[1]),
                          f.rect(door_u - half - jamb, wy[0], door_u + half + jamb, wy[1]),
                          f.rect(leaf_u[0], leaf_v[0], leaf_u[1], leaf_v[1]), int(spec.get("look", i % 4 + 1))))
    res = float(cfg["resolution"])
    pictures = []
    for p in cfg.get("pictures", ()):
        x, left, k = (tuple(p) + (0,))[:3]
        f, hw = frames[int(k)], specs[int(k)]["width"] / 2
        v = (hw, hw + res) if left else (-hw - res, -hw)
        pictures.append((f.rect(x - 0.4, v[0], x + 0.4, v[1]), MATERIAL_ID["picture"]))
    return tuple(corridors), tuple(rooms), tuple(pictures)


def _overlap(a, b, eps=1e-6) -> bool:
    return a[0] < b[2] - eps and b[0] < a[2] - eps and a[1] < b[3] - eps and b[1] < a[3] - eps


def _grow(rect, d) -> tuple:
    return (rect[0] - d, rect[1] - d, rect[2] + d, rect[3] + d)


def layout_problem(corridors, rooms, wall) -> str:
    """'' when the layout is valid, else what is wrong: a room past its segment's ends, two rooms'
    walls overlapping, or a room's walls reaching into another segment's floor."""
    for r in rooms:
        lane = corridors[r.host].lane
        u0, u1 = sorted(np.dot(np.subtract(p, lane.start), lane.direction()) for p in (r.interior[:2], r.interior[2:]))
        if u0 < -1e-6 or u1 > lane.length() + 1e-6:
            return f"room {r.index} extends past the corridor ends"
        outer = _grow(r.interior, wall)
        for s in rooms[r.index:]:
            if _overlap(outer, _grow(s.interior, wall)):
                return f"rooms {r.index} and {s.index} overlap"
        for k, c in enumerate(corridors):
            if _overlap(outer, c.floor):
                return f"room {r.index} reaches into corridor {c.lane.name}"
    return ""


def make_building(cfg: dict) -> Building:
    """BUILDING config (experiments/nav.py) -> Building."""
    for key in ("corridor_width", "wall", "door_width", "aisle_width", "rooms", "resolution"):
        if key not in cfg:
            raise UserError(f"building config: missing {key!r}")
    if "corridor_length" not in cfg and not cfg.get("corridors"):
        raise UserError("building config: missing 'corridor_length' (or 'corridors')")
    wall = float(cfg["wall"])
    corridors, rooms, _ = _layout(cfg, (0.0, 0.0))
    rects = [_grow(c.floor, wall) for c in corridors] + [_grow(r.interior, wall) for r in rooms]
    lo, hi = np.min([r[:2] for r in rects], 0), np.max([r[2:] for r in rects], 0)
    corridors, rooms, pictures = _layout(cfg, tuple(float(v) for v in MARGIN - lo))
    problem = layout_problem(corridors, rooms, wall)
    if problem:
        raise UserError(f"building config: {problem}")
    size = tuple(float(v) for v in hi - lo + 2 * MARGIN)
    return Building(size, corridors, rooms, wall, float(cfg["door_width"]), float(cfg["resolution"]),
                    int(cfg.get("appearance_seed", 0)), float(cfg.get("lighting", 1.0)), pictures)


def lanes(building: Building) -> tuple:
    """All walkable lanes: the corridor segments, then A and B of each room."""
    return tuple(c.lane for c in building.corridors) + tuple(lane for r in building.rooms for lane in (r.aisle_a, r.aisle_b))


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

    wall = building.wall
    for c in building.corridors:
        fill(_grow(c.floor, wall), classes.STRUCTURE, c.material, CEILING)
    for room in building.rooms:
        fill(_grow(room.interior, wall), classes.STRUCTURE, f"room{room.look}_wall", CEILING)
    for c in building.corridors:  # the corridor face of shared walls (half their thickness) looks like the corridor
        x0, y0, x1, y1 = c.floor
        along_x = abs(c.lane.end[1] - c.lane.start[1]) < 1e-9
        face = (x0 - wall, y0 - wall / 2, x1 + wall, y1 + wall / 2) if along_x else (x0 - wall / 2, y0 - wall, x1 + wall / 2, y1 + wall)
        fill(face, classes.STRUCTURE, c.material, CEILING)
    for c in building.corridors:
        for rect, material in c.ends:
            fill(rect, classes.STRUCTURE, material, CEILING)
    for rect, _ in building.pictures:  # a frame on the wall's corridor face, 0.9-1.7 m
        fill(rect, classes.ID["picture"], "picture", 1.7, 0.9)
    for c in reversed(building.corridors):
        fill(c.floor, classes.FREE_SPACE, "corridor_floor", floor="corridor_floor")
    for room in building.rooms:
        look = room.look
        fill(room.interior, classes.FREE_SPACE, f"room{look}_floor", floor=f"room{look}_floor")
        fill(room.frame, classes.DOOR, "door_frame", CEILING)
        fill(room.doorway, classes.DOOR, "door_frame", CEILING, DOOR_HEIGHT, floor=f"room{look}_floor")
        fill(room.leaf, classes.DOOR, "door_leaf", DOOR_HEIGHT)  # the open leaf, flat against the wall's inner face
        for rect, cls, height, mat in room.furniture:
            fill(rect, cls, MATERIALS[mat], height)
    grid["resolution"] = res
    return grid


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


SHAPES = ("straight", "L", "T")


def _door_clear(spec, corridors, cfg) -> bool:
    """A candidate room's door is >= 1.8 m along its segment from every other door there and from
    the segment's joints (a branch's mouth, a bend's corner), so rotation windows never overlap."""
    aw, host = cfg["aisle_width"], spec["corridor"]
    door = spec["x"] + (aw / 2 if spec["door_west"] else spec["width"] - aw / 2)
    others = [r["x"] + (aw / 2 if r["door_west"] else r["width"] - aw / 2) for r in cfg["rooms"] if r["corridor"] == host]
    joints = [c.get("at", corridors[host]["length"]) for c in corridors[1:] if c["parent"] == host]
    joints += [0.0] if host > 0 else []
    lo = corridors[host]["width"] / 2 + 1.0 if host > 0 else 0.0
    return door > lo and all(abs(door - p) >= 1.8 for p in others + joints)


def generate(base: dict, seed: int, shape: str = None, rooms: tuple = (4, 6)) -> dict:
    """A new building config from `base` (its wall, door, aisle, clearance and resolution): a
    corridor of `shape` ("straight"; "L": a bend left or right; "T": a branch from the side of the
    first segment; default SHAPES[seed % 3]), segment lengths and width drawn, rooms[0]..rooms[1]
    rooms on random segments and sides (sizes, door ends, styles and distinct looks drawn; their
    numbering is their placement order, so room order along the corridor is random), pictures,
    furniture, colours and light level. Rejection-sampled until make_building accepts it."""
    rng = np.random.default_rng(seed)
    shape = SHAPES[seed % len(SHAPES)] if shape is None else shape
    width = float(rng.uniform(1.8, 2.2))
    if shape == "straight":
        corridors = [dict(length=float(rng.uniform(15.0, 20.0)))]
    elif shape == "L":
        corridors = [dict(length=float(rng.uniform(10.0, 13.0))),
                     dict(length=float(rng.uniform(8.0, 11.0)), parent=0, joint="bend", side=int(rng.choice([-1, 1])))]
    elif shape == "T":
        first = float(rng.uniform(15.0, 19.0))
        corridors = [dict(length=first), dict(length=float(rng.uniform(7.0, 10.0)), parent=0, joint="branch",
                                             side=int(rng.choice([-1, 1])), at=float(rng.uniform(0.4, 0.6) * first))]
    else:
        raise UserError(f"building generator: unknown shape {shape!r} (known: {', '.join(SHAPES)})")
    corridors = [dict(c, width=width) for c in corridors]
    keep = {k: base[k] for k in ("wall", "door_width", "aisle_width", "clearance", "resolution")}
    cfg = dict(keep, corridor_width=width, corridors=corridors, rooms=[], furniture_seed=int(rng.integers(1 << 30)),
               appearance_seed=int(rng.integers(1 << 30)), lighting=float(rng.uniform(0.8, 1.15)))
    n_rooms = int(rng.integers(rooms[0], rooms[1] + 1))
    lengths = np.array([c["length"] for c in corridors])
    looks = rng.permutation(LOOKS) + 1
    for _ in range(2000):
        if len(cfg["rooms"]) == n_rooms:
            break
        host = int(rng.choice(len(corridors), p=lengths / lengths.sum()))
        w = float(rng.uniform(3.4, 4.4))
        if corridors[host]["length"] < w + 0.4:
            continue
        spec = dict(side=int(rng.choice([-1, 1])), x=float(rng.uniform(0.1, corridors[host]["length"] - w - 0.1)), width=w,
                    depth=float(rng.uniform(3.6, 5.0)), door_west=bool(rng.random() < 0.5),
                    style=str(rng.choice(sorted(STYLES))), corridor=host, look=int(looks[len(cfg["rooms"])]))
        if not _door_clear(spec, corridors, cfg):
            continue
        trial = dict(cfg, rooms=cfg["rooms"] + [spec])
        try:
            make_building(trial)
        except UserError:
            continue
        cfg = trial
    if len(cfg["rooms"]) < rooms[0]:
        raise UserError(f"building generator: seed {seed} ({shape}) fits only {len(cfg['rooms'])} rooms")
    cfg["pictures"] = [(float(rng.uniform(0.5, c["length"] - 0.5)), bool(rng.random() < 0.5), k)
                       for k, c in enumerate(corridors) for _ in range(int(c["length"] // 4))]
    return cfg
