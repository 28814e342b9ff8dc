"""House layout: footprint, rooms, walls, doors and windows; `build_house(rng)` puts it together.

`build_house(rng)` -> dict with the arrays of a `Scene` (labels, heights, bottoms, material,
floor_material at RES metres a cell), "resolution", "ceiling_height", "rooms" (tuple of Room) and
"problems" (list of str: required objects that found no place; empty when all went well).
Everything random comes from `rng` (numpy Generator), so one seed gives one house.

Layout: a rectangular footprint, either a corridor along its long axis with rooms on both sides
or a binary space partition into rooms of 2.2 m or more; walls 0.1 m thick; a random spanning
tree of adjacent rooms (plus a few extra links) gets doorways (a lintel labelled door above
free floor, and usually an open door leaf); outer walls get windows (structure, glass material).
Room types follow size: the largest is the living room, then the kitchen, the smallest a
bathroom, the rest bedrooms, dining rooms, offices, gyms and bathrooms. Furniture comes from
`rsmp_jax.sim.furniture`.
"""

import numpy as np

from rsmp_jax.classes import ID
from rsmp_jax.sim.canvas import (
    CEILING,
    LINTEL,
    MARGIN,
    MIN_ROOM,
    RES,
    SIDES,
    WALL,
    Canvas,
    cells,
    inside,
)
from rsmp_jax.sim.furniture import FLOORS, FURNISH, free_rect_center
from rsmp_jax.sim.materials import MATERIAL as M
from rsmp_jax.sim.scene import Room


def _split(rng, box, out):
    r0, c0, r1, c1 = box
    h, w = (r1 - r0) * RES, (c1 - c0) * RES
    big = max(h, w) > 5.5 or (h * w > 18 and rng.random() < 0.6)
    if not big or max(h, w) < 2 * MIN_ROOM + WALL * RES:
        out.append(box)
        return
    along_rows = h > w if abs(h - w) > 0.5 else rng.random() < 0.5
    n = r1 - r0 if along_rows else c1 - c0
    lo, hi = cells(MIN_ROOM), n - cells(MIN_ROOM) - WALL
    cut = int(np.clip(int(n * rng.uniform(0.35, 0.65)), lo, hi))
    if along_rows:
        _split(rng, (r0, c0, r0 + cut, c1), out)
        _split(rng, (r0 + cut + WALL, c0, r1, c1), out)
    else:
        _split(rng, (r0, c0, r1, c0 + cut), out)
        _split(rng, (r0, c0 + cut + WALL, r1, c1), out)


def _strip(rng, box, along_rows, out):
    """Rooms side by side along a corridor: cut `box` across its length into 2.5-5 m rooms."""
    r0, c0, r1, c1 = box
    start, end = (c0, c1) if along_rows else (r0, r1)
    while end - start > 0:
        width = cells(rng.uniform(2.5, 5.0))
        if end - start - width - WALL < cells(MIN_ROOM):
            width = end - start
        out.append((r0, start, r1, start + width) if along_rows else (start, c0, start + width, c1))
        start += width + WALL


def _layout(rng):
    """Footprint size (rows, cols) and room boxes, the corridor first if there is one."""
    width_m, height_m = rng.uniform(8.0, 14.0), rng.uniform(7.0, 12.0)
    h, w = cells(height_m), cells(width_m)
    shape = (h + 2 * MARGIN + 2 * WALL, w + 2 * MARGIN + 2 * WALL)
    inner = (MARGIN + WALL, MARGIN + WALL, MARGIN + WALL + h, MARGIN + WALL + w)
    rooms = []
    if max(width_m, height_m) >= 9.0 and rng.random() < 0.5:
        along_rows = width_m >= height_m  # the corridor runs along the long axis
        cw = cells(rng.uniform(1.2, 1.6))
        span = (inner[2] - inner[0]) if along_rows else (inner[3] - inner[1])
        at = int(span * rng.uniform(0.4, 0.6)) - cw // 2
        r0, c0, r1, c1 = inner
        if along_rows:
            corridor_box = (r0 + at, c0, r0 + at + cw, c1)
            sides = [(r0, c0, r0 + at - WALL, c1), (r0 + at + cw + WALL, c0, r1, c1)]
        else:
            corridor_box = (r0, c0 + at, r1, c0 + at + cw)
            sides = [(r0, c0, r1, c0 + at - WALL), (r0, c0 + at + cw + WALL, r1, c1)]
        rooms.append(("corridor", corridor_box))
        for side in sides:
            boxes = []
            _strip(rng, side, along_rows, boxes)
            rooms += [(None, b) for b in boxes]
    else:
        boxes = []
        _split(rng, inner, boxes)
        rooms += [(None, b) for b in boxes]
    return shape, inner, rooms


def _assign_types(rng, rooms):
    free = [i for i, (kind, _) in enumerate(rooms) if kind is None]
    area = {i: (b[2] - b[0]) * (b[3] - b[1]) for i, (_, b) in enumerate(rooms)}
    order = sorted(free, key=lambda i: -area[i])
    kinds = {}
    if order:
        kinds[order[0]] = "living"
    if len(order) > 1:
        kinds[order[-1]] = "bathroom"
    if len(order) > 2:
        kinds[order[1]] = "kitchen"
    bag = ["bedroom", "bedroom", "dining", "office", "gym", "bathroom", "bedroom", "dining", "office", "gym"]
    rest = [i for i in order if i not in kinds]
    picks = rng.permutation(bag)
    for k, i in enumerate(rest):
        kinds[i] = "bathroom" if area[i] * RES * RES < 5.0 and rng.random() < 0.5 else str(picks[k % len(picks)])
    return [(kinds.get(i, kind), box) for i, (kind, box) in enumerate(rooms)]


def _shared_walls(a, b, min_len):
    """Doorway candidates between room boxes a and b: (wall rect across the shared wall, axis, lo, hi)."""
    ar0, ac0, ar1, ac1 = a
    br0, bc0, br1, bc1 = b
    if ac1 + WALL == bc0 or bc1 + WALL == ac0:
        lo, hi = max(ar0, br0), min(ar1, br1)
        col = ac1 if ac1 + WALL == bc0 else bc1
        if hi - lo >= min_len:
            return "cols", col, lo, hi
    if ar1 + WALL == br0 or br1 + WALL == ar0:
        lo, hi = max(ac0, bc0), min(ac1, bc1)
        row = ar1 if ar1 + WALL == br0 else br1
        if hi - lo >= min_len:
            return "rows", row, lo, hi
    return None


def _doors(canvas, rng, rooms):
    n = len(rooms)
    door_w = cells(0.9)
    edges = {}
    for i in range(n):
        for j in range(i + 1, n):
            wall = _shared_walls(rooms[i][1], rooms[j][1], door_w + 2 * cells(0.15))
            if wall:
                edges[(i, j)] = wall
    # A random spanning tree grown from the corridor or the living room, plus a few extra links.
    hub = next((i for i, (k, _) in enumerate(rooms) if k == "corridor"),
               next((i for i, (k, _) in enumerate(rooms) if k == "living"), 0))
    linked, chosen = {hub}, []
    while len(linked) < n:
        frontier = [e for e in edges if (e[0] in linked) != (e[1] in linked)]
        if not frontier:
            return False
        # Prefer links through the hub and avoid bathrooms as thoroughfares.
        weights = np.array([3.0 if hub in e else (0.3 if "bathroom" in (rooms[e[0]][0], rooms[e[1]][0]) and
                                                   (e[0] in linked and rooms[e[0]][0] == "bathroom" or
                                                    e[1] in linked and rooms[e[1]][0] == "bathroom") else 1.0)
                            for e in frontier])
        e = frontier[rng.choice(len(frontier), p=weights / weights.sum())]
        chosen.append(e)
        linked |= set(e)
    chosen += [e for e in edges if e not in chosen and rng.random() < 0.15
               and "bathroom" not in (rooms[e[0]][0], rooms[e[1]][0])]
    for e in chosen:
        axis, line, lo, hi = edges[e]
        at = int(rng.integers(lo + cells(0.15), hi - door_w - cells(0.15) + 1))
        if axis == "cols":
            rect = (at, line, at + door_w, line + WALL)
        else:
            rect = (line, at, line + WALL, at + door_w)
        canvas.paint(rect, "door", LINTEL, CEILING, M["door_frame"])
        canvas.floor[rect[0]:rect[2], rect[1]:rect[3]] = canvas.floor[rect[0] - (axis == "rows"), rect[1] - (axis == "cols")]
        for room in (rooms[e[0]][1], rooms[e[1]][1]):  # walkways on both sides
            _keep_clear(canvas, rect, room, axis)
        # The open leaf swings into a room, never into the corridor (it would block the way).
        into = [rooms[k][1] for k in e if rooms[k][0] != "corridor"]
        if into:
            _door_leaf(canvas, rng, rect, into[rng.integers(len(into))], axis)
    return True


def _keep_clear(canvas, door, room, axis):
    r0, c0, r1, c1 = door
    pad, depth = cells(0.2), cells(1.0)
    if axis == "cols":
        zone = (r0 - pad, c0 - depth, r1 + pad, c1 + depth)
    else:
        zone = (r0 - depth, c0 - pad, r1 + depth, c1 + pad)
    zr0, zc0 = max(zone[0], room[0]), max(zone[1], room[1])
    zr1, zc1 = min(zone[2], room[2]), min(zone[3], room[3])
    if zr1 > zr0 and zc1 > zc0:
        canvas.keepout[zr0:zr1, zc0:zc1] = True


def _door_leaf(canvas, rng, door, room, axis):
    """An open door: a thin panel perpendicular to the wall at one jamb, inside `room` (70 %)."""
    if rng.random() > 0.7:
        return
    r0, c0, r1, c1 = door
    if axis == "cols":
        width = r1 - r0
        row = r0 if rng.random() < 0.5 else r1 - 1
        leaf = (row, c0 - width, row + 1, c0) if room[3] <= c0 else (row, c1, row + 1, c1 + width)
    else:
        width = c1 - c0
        col = c0 if rng.random() < 0.5 else c1 - 1
        leaf = (r0 - width, col, r0, col + 1) if room[2] <= r0 else (r1, col, r1 + width, col + 1)
    if inside(leaf, room):
        canvas.paint(leaf, "door", 0.0, LINTEL, M["door"])


def _windows(canvas, rng, rooms, inner):
    for kind, (r0, c0, r1, c1) in rooms:
        for side in SIDES:
            outer = {"N": r0 == inner[0], "S": r1 == inner[2], "W": c0 == inner[1], "E": c1 == inner[3]}[side]
            if not outer or kind == "corridor" and rng.random() < 0.7:
                continue
            length = c1 - c0 if side in "NS" else r1 - r0
            for _ in range(int(rng.choice([0, 1, 1, 2]))):
                w = cells(rng.uniform(0.8, 1.6))
                if length - w - 2 * cells(0.3) < 0:
                    continue
                at = int(rng.integers(cells(0.3), length - w - cells(0.3) + 1))
                if side == "N":
                    rect = (r0 - WALL, c0 + at, r0, c0 + at + w)
                elif side == "S":
                    rect = (r1, c0 + at, r1 + WALL, c0 + at + w)
                elif side == "W":
                    rect = (r0 + at, c0 - WALL, r0 + at + w, c0)
                else:
                    rect = (r0 + at, c1, r0 + at + w, c1 + WALL)
                canvas.material[rect[0]:rect[2], rect[1]:rect[3]] = M["window"]


def build_house(rng) -> dict:
    shape, inner, rooms = _layout(rng)
    rooms = _assign_types(rng, rooms)
    canvas = Canvas(shape)
    wall = M[("wall", "wall_blue", "wall_green", "wall_yellow")[rng.integers(4)]]
    r0, c0, r1, c1 = inner
    canvas.paint((r0 - WALL, c0 - WALL, r1 + WALL, c1 + WALL), "structure", 0.0, CEILING, wall)
    for kind, (a, b, c, d) in rooms:
        canvas.labels[a:c, b:d] = ID["free_space"]
        canvas.heights[a:c, b:d] = 0.0
        canvas.material[a:c, b:d] = M["void"]
        floor = FLOORS[kind]
        canvas.floor[a:c, b:d] = M[floor[rng.integers(len(floor))]]
        canvas.taken[a:c, b:d] = False
    problems = []
    if not _doors(canvas, rng, rooms):
        problems.append("rooms cannot all be linked by doors")
    _windows(canvas, rng, rooms, inner)
    for kind, box in rooms:
        FURNISH[kind](canvas, rng, box, problems)
    if rng.random() < 0.3:  # a column in a big room
        kind, box = max(rooms, key=lambda kb: (kb[1][2] - kb[1][0]) * (kb[1][3] - kb[1][1]))
        rect = free_rect_center(canvas, rng, box, 0.3, 0.3, margin_m=0.8)
        if rect:
            canvas.paint(rect, "structure", 0.0, CEILING, wall)
    return {"labels": canvas.labels, "heights": canvas.heights, "bottoms": canvas.bottoms,
            "material": canvas.material, "floor_material": canvas.floor, "resolution": RES,
            "ceiling_height": CEILING, "rooms": tuple(Room(kind, tuple(int(v) for v in box)) for kind, box in rooms),
            "problems": problems}
