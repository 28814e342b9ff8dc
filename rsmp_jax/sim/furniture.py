"""Furniture: object shapes and the furnishers of each room type, placed by the rules of real homes.

Chairs around tables, stools along kitchen islands, cushions on sofas and beds, the TV on the
wall facing the sofa, towels beside showers, baths and sinks, toilets beside sinks, chests of
drawers beside beds, pictures on walls, plants in corners, fireplaces on living-room walls,
appliances on and in kitchen counters, gym equipment with benches (seating) (DESIGN.md section 4).
`FURNISH[kind](canvas, rng, box, problems)` furnishes one room box of a `canvas.Canvas`, appending
to `problems` (list of str) each required object that found no place; `FLOORS[kind]` lists the
floor materials a room of that kind may get. Objects are parts in the local wall frame of
`rsmp_jax.sim.canvas` (cells; heights in metres).
"""

import numpy as np

from rsmp_jax.sim.canvas import (
    OPPOSITE,
    RES,
    SIDES,
    cells,
    inside,
    place,
    room_depth,
    to_rect,
    try_wall,
    wall_length,
)
from rsmp_jax.sim.materials import MATERIAL as M


def _box(u_m, v_m, label, top, material, bottom=0.0, u0=0, v0=0):
    return ((u0, v0, u0 + cells(u_m), v0 + cells(v_m)), label, bottom, top, material)


def sofa(rng, length_m, material):
    n, d = cells(length_m), cells(0.9)
    arm, back = cells(0.15), cells(0.2)
    return [((0, 0, n, back), "sofa", 0.0, 0.85, material),
            ((0, back, arm, d), "sofa", 0.0, 0.62, material),
            ((n - arm, back, n, d), "sofa", 0.0, 0.62, material),
            ((arm, back, n - arm, d), "sofa", 0.0, 0.45, material)]


def cushions_on(seat, count, material, top):
    """`count` cushions along the back of a seat part (u0, v0, u1, v1), as parts of the same frame."""
    u0, v0, u1, v1 = seat
    size = cells(0.4)
    return [((int(g), v0, int(g) + size, v0 + cells(0.25)), "cushion", 0.0, top, material)
            for g in np.linspace(u0, u1 - size, count)]


def bed(width_m, material):
    w, d = cells(width_m), cells(2.0)
    return [((0, 0, w, cells(0.08)), "bed", 0.0, 1.0, M["wood"]),
            ((0, cells(0.08), w, d), "bed", 0.0, 0.55, material)]


def chair(material):
    """A chair whose back is at v = 0 (it faces +v)."""
    return [((0, 0, cells(0.45), cells(0.08)), "chair", 0.0, 0.9, material),
            ((0, cells(0.08), cells(0.45), cells(0.45)), "chair", 0.0, 0.46, material)]


def table_legs(rect, height, material):
    """The four corner legs (cells of the table's rect, floor to top) of a table whose top is an overhang."""
    r0, c0, r1, c1 = rect
    return [((r, c, r + 1, c + 1), "table", 0.0, height, material) for r in (r0, r1 - 1) for c in (c0, c1 - 1)]


# ---------------------------------------------------------------- room furnishers
def free_rect_center(canvas, rng, box, u_m, v_m, margin_m=0.6, tries=40):
    """A free rect of u_m x v_m metres with margin_m of free floor around it, in the room interior."""
    r0, c0, r1, c1 = box
    h, w, m = cells(v_m), cells(u_m), cells(margin_m)
    for _ in range(tries):
        if r1 - r0 - h - 2 * m < 0 or c1 - c0 - w - 2 * m < 0:
            return None
        r = int(rng.integers(r0 + m, r1 - h - m + 1))
        c = int(rng.integers(c0 + m, c1 - w - m + 1))
        if canvas.free((r, c, r + h, c + w)) and canvas.free((r - m, c - m, r + h + m, c + w + m), keepout=False):
            return r, c, r + h, c + w
    return None


def _table_with_chairs(canvas, rng, box, u_m, v_m, height, material, chair_material, problems, kind):
    """A table in the open with chairs facing it on its sides; `problems` is None if optional."""
    for scale in (1.0, 0.8, 0.65):  # shrink the table until it fits
        rect = free_rect_center(canvas, rng, box, u_m * scale, v_m * scale, margin_m=0.55)
        if rect is not None:
            break
    if rect is None:
        if problems is not None:
            problems.append(f"{kind}: no room for a table")
        return None
    r0, c0, r1, c1 = rect
    for side in SIDES:  # chairs along every side (most of the time), facing the table
        length = wall_length(rect, side)
        n_chairs = max(1, int(length * RES / 0.6)) if rng.random() < 0.9 else 0
        for k in range(n_chairs):
            centre = int((k + 0.5) * length / n_chairs) - cells(0.45) // 2
            # In the strip just outside this side, the chair's back (v = 0) is away from the table.
            outer = _outer_box(rect, side, cells(0.45) + cells(rng.uniform(0.0, 0.15)))
            place(canvas, outer, side, centre, chair(chair_material))
    canvas.paint(rect, "table", height - 0.05, height, material)
    for leg in table_legs(rect, height, material):
        canvas.paint(*leg)
    canvas.keepout[max(r0 - 12, 0):r1 + 12, max(c0 - 12, 0):c1 + 12] = True
    return rect


def _outer_box(tbox, side, depth):
    """The strip of `depth` cells outside side `side` of tbox, as a box whose `side` wall is its far edge."""
    r0, c0, r1, c1 = tbox
    if side == "N":
        return r0 - depth, c0, r0, c1
    if side == "S":
        return r1, c0, r1 + depth, c1
    if side == "W":
        return r0, c0 - depth, r1, c0
    return r0, c1, r1, c1 + depth


def _corners(box, size):
    r0, c0, r1, c1 = box
    return [(r0, c0), (r0, c1 - size), (r1 - size, c0), (r1 - size, c1 - size)]


def _plants(canvas, rng, box, count):
    size = cells(rng.uniform(0.3, 0.5))
    corners = _corners(box, size)
    for i in rng.permutation(len(corners))[:count]:
        r, c = corners[i]
        rect = (r, c, r + size, c + size)
        if canvas.free(rect):
            canvas.paint(rect, "plant", 0.0, float(rng.uniform(0.5, 1.6)), M["plant"])


def _pictures(canvas, rng, box, count):
    for _ in range(count):
        width = cells(rng.uniform(0.4, 1.0))
        bottom = float(rng.uniform(1.2, 1.5))
        try_wall(canvas, rng, box, [((0, 0, width, 1), "picture", bottom, bottom + rng.uniform(0.35, 0.7),
                                      M["picture"])], tries=10)


def _towel_near(canvas, rng, box, near_rects, tries=20):
    """A towel hanging on a wall within ~0.6 m of one of near_rects."""
    for _ in range(tries):
        side = SIDES[rng.integers(4)]
        width = cells(rng.uniform(0.3, 0.6))
        span = wall_length(box, side) - width
        if span < 0:
            continue
        off = int(rng.integers(span + 1))
        rect = to_rect(box, side, off, (0, 0, width, 1))
        if any(_distance(rect, n) <= cells(0.6) for n in near_rects) and canvas.free(rect, keepout=False):
            canvas.paint(rect, "towel", 0.8, float(rng.uniform(1.3, 1.6)), M["towel"])
            return True
    return False


def _distance(a, b):
    """Chebyshev gap between two cell rects (0 when they touch or overlap)."""
    dr = max(a[0] - b[2], b[0] - a[2], 0)
    dc = max(a[1] - b[3], b[1] - a[3], 0)
    return max(dr, dc)


def _other(canvas, rng, box, count):
    """Lamps, boxes and shelves: the 'other' class."""
    for _ in range(count):
        if rng.random() < 0.5:
            parts = [_box(0.3, 0.3, "other", float(rng.uniform(1.2, 1.7)), M["other"])]  # lamp
        else:
            parts = [_box(rng.uniform(0.6, 1.2), 0.35, "other", float(rng.uniform(0.8, 2.0)), M["wood_light"])]
        try_wall(canvas, rng, box, parts, tries=10)


def living(canvas, rng, box, problems):
    fabric = M[("fabric_red", "fabric_blue", "fabric_grey", "fabric_beige")[rng.integers(4)]]
    length = min(rng.uniform(1.6, 2.4), wall_length(box, "N") * RES - 0.4, wall_length(box, "W") * RES - 0.4)
    parts = [(tuple(np.add(p[0], (0, 1, 0, 1))),) + p[1:] for p in sofa(rng, length, fabric)]
    placed = try_wall(canvas, rng, box, parts, clear=cells(1.2))
    if placed is None:
        problems.append("living: no wall for the sofa")
        return
    side, off, rects = placed
    cushion = M["fabric_beige"] if fabric != M["fabric_beige"] else M["fabric_red"]
    for part in cushions_on(parts[3][0], int(rng.integers(2, 4)), cushion, 0.62):
        canvas.paint(to_rect(box, side, off, part[0]), *part[1:])
    # A coffee table in front of the sofa, and the TV on the opposite wall, centred on the sofa
    # (N/S and W/E walls share their u axis, so the same offset faces the sofa).
    n = cells(length)
    ct = cells(min(1.1, length - 0.4))
    coffee = to_rect(box, side, off + (n - ct) // 2, (0, cells(1.35), ct, cells(1.9)))
    if inside(coffee, box) and not canvas.taken[coffee[0]:coffee[2], coffee[1]:coffee[3]].any():
        canvas.paint(coffee, "table", 0.0, 0.45, M["wood"])
    tv_side = OPPOSITE[side]
    tv_w, stand_w = cells(rng.uniform(0.9, 1.4)), cells(1.5)
    stand = [((0, 2, stand_w, 2 + cells(0.4)), "cabinet", 0.0, 0.5, M["wood"]),
             (((stand_w - tv_w) // 2, 0, (stand_w - tv_w) // 2 + tv_w, 2), "tv_monitor", 0.55, 1.2, M["screen"])]
    if not place(canvas, box, tv_side, off + n // 2 - stand_w // 2, stand):
        try_wall(canvas, rng, box, stand, sides=(tv_side,), tries=10)  # else no TV in this room
    if rng.random() < 0.6:
        fire = [((0, 0, cells(1.3), cells(0.45)), "fireplace", 0.0, 1.1, M["brick"])]
        try_wall(canvas, rng, box, fire, sides=tuple(s for s in SIDES if s not in (side, tv_side)), clear=cells(0.6))
    if rng.random() < 0.5:  # an armchair near the coffee table
        try_wall(canvas, rng, box, [(tuple(np.add(p[0], (0, 1, 0, 1))),) + p[1:] for p in chair(fabric)], tries=10)
    if rng.random() < 0.4:  # an ottoman / bench: seating
        rect = free_rect_center(canvas, rng, box, 0.6, 0.5, margin_m=0.4)
        if rect:
            canvas.paint(rect, "seating", 0.0, 0.42, fabric)
    if rng.random() < 0.5:
        try_wall(canvas, rng, box, [_box(rng.uniform(0.8, 1.6), 0.45, "cabinet", float(rng.uniform(0.8, 2.0)), M["wood"])], tries=10)
    _plants(canvas, rng, box, int(rng.integers(1, 3)))
    _pictures(canvas, rng, box, int(rng.integers(1, 4)))
    _other(canvas, rng, box, int(rng.integers(0, 3)))


def kitchen(canvas, rng, box, problems):
    depth = cells(0.6)
    runs = [(side,) + _longest_free_run(canvas, box, side, depth) for side in rng.permutation(SIDES)]
    side, start, length = max(runs, key=lambda r: r[2])
    if length < cells(1.6):
        problems.append("kitchen: no free wall for the counter")
        return
    run = _shift(box, side, start)  # the run's frame: offsets below count from its start
    canvas.paint(to_rect(run, side, 0, (0, 0, length, depth)), "counter", 0.0, 0.9, M["stone"])
    # In the run: fridge at one end, a tall cabinet next to it, stove and sink; on it, small appliances.
    slots = []
    u = 0
    fridge_w = cells(0.7)
    canvas.paint(to_rect(run, side, 0, (u, 0, u + fridge_w, cells(0.7))), "appliances", 0.0, 1.8, M["metal"])
    u += fridge_w
    if rng.random() < 0.6:
        canvas.paint(to_rect(run, side, 0, (u, 0, u + cells(0.6), depth)), "cabinet", 0.0, 2.1, M["wood_light"])
        u += cells(0.6)
    rest = length - u
    for label, width, top, mat in (("appliances", cells(0.6), 0.92, M["metal"]),
                                   ("sink", cells(0.7), 0.88, M["metal"])):
        if rest >= width:
            at = u + int(rng.integers(0, rest - width + 1))
            slot = (at, 0, at + width, depth)
            if any(s[0] < slot[2] and slot[0] < s[2] for s in slots):
                continue
            slots.append(slot)
            canvas.paint(to_rect(run, side, 0, slot), label, 0.0, top, mat)
    for _ in range(int(rng.integers(1, 4))):  # microwave, kettle, coffee machine on the counter top
        width = cells(rng.uniform(0.25, 0.5))
        at = u + int(rng.integers(0, max(rest - width, 1)))
        part = (at, 0, at + width, cells(0.35))
        if not any(s[0] < part[2] and part[0] < s[2] for s in slots):
            canvas.paint(to_rect(run, side, 0, part), "appliances", 0.0, 0.9 + rng.uniform(0.2, 0.35), M["metal"])
            slots.append(part)
    # An island with stools along its room side, or a small table with chairs.
    if room_depth(run, side) * RES >= 3.6 and length * RES >= 2.6:
        island_len = cells(min(2.0, length * RES - 1.2))
        v0 = depth + cells(1.0)
        isl = to_rect(run, side, (length - island_len) // 2, (0, v0, island_len, v0 + cells(0.9)))
        if canvas.free(isl, keepout=False):
            canvas.paint(isl, "counter", 0.0, 0.92, M["stone"])
            n_stools = max(1, island_len // cells(0.55))
            for k in range(n_stools):
                at = (length - island_len) // 2 + int((k + 0.5) * island_len / n_stools) - cells(0.35) // 2
                st = to_rect(run, side, at, (0, v0 + cells(0.9) + cells(0.1), cells(0.35), v0 + cells(0.9) + cells(0.45)))
                if canvas.free(st, keepout=False) and inside(st, run):
                    canvas.paint(st, "stool", 0.0, 0.7, M["wood"])
    elif rng.random() < 0.7:
        _table_with_chairs(canvas, rng, box, 1.0, 0.8, 0.75, M["wood_light"], M["wood"], None, "kitchen")
    _plants(canvas, rng, box, int(rng.integers(0, 2)))
    _pictures(canvas, rng, box, int(rng.integers(0, 2)))
    _other(canvas, rng, box, int(rng.integers(0, 2)))


def _longest_free_run(canvas, box, side, depth):
    """(start, length) in cells of the longest stretch of `side` whose `depth` cells off the wall are free."""
    n = wall_length(box, side)
    ok = np.array([canvas.free(to_rect(box, side, u, (0, 0, 1, depth))) for u in range(n)] + [False])
    best, start = (0, 0), None
    for u, good in enumerate(ok):
        if good and start is None:
            start = u
        elif not good and start is not None:
            best = max(best, (u - start, start))
            start = None
    return best[1], best[0]


def _shift(box, side, start):
    """The room box seen from a frame whose u = 0 lies `start` cells along `side`'s wall."""
    r0, c0, r1, c1 = box
    return (r0, c0 + start, r1, c1) if side in "NS" else (r0 + start, c0, r1, c1)


def dining(canvas, rng, box, problems):
    size = (rng.uniform(1.4, 2.0), rng.uniform(0.8, 1.0))
    if wall_length(box, "N") < wall_length(box, "W"):
        size = size[::-1]
    chairs = M[("wood", "fabric_grey", "wood_light")[rng.integers(3)]]
    _table_with_chairs(canvas, rng, box, size[0], size[1], 0.75, M["wood"], chairs, problems, "dining")
    if rng.random() < 0.7:
        try_wall(canvas, rng, box, [_box(rng.uniform(1.0, 1.8), 0.45, "cabinet", 0.9, M["wood"])], tries=15)
    _plants(canvas, rng, box, int(rng.integers(1, 3)))
    _pictures(canvas, rng, box, int(rng.integers(1, 3)))
    _other(canvas, rng, box, int(rng.integers(0, 2)))


def bedroom(canvas, rng, box, problems):
    longest = max(wall_length(box, "N"), wall_length(box, "W")) * RES
    width = float(rng.choice([w for w in (0.9, 1.4, 1.6, 1.8) if w + 1.0 <= longest] or [0.9]))
    cover = M[("fabric_blue", "fabric_beige", "fabric_grey", "fabric_red")[rng.integers(4)]]
    nightstand = cells(0.45)
    parts = [(tuple(np.add(p[0], (nightstand, 1, nightstand, 1))),) + p[1:] for p in bed(width, cover)]
    placed = try_wall(canvas, rng, box, parts, clear=cells(0.3), tries=40)
    if placed is None:  # no room for nightstands: a single bed alone
        nightstand, width = 0, 0.9
        parts = [(tuple(np.add(p[0], (0, 1, 0, 1))),) + p[1:] for p in bed(width, cover)]
        placed = try_wall(canvas, rng, box, parts, tries=40)
    if placed is None:
        problems.append("bedroom: no wall for the bed")
        return
    side, off, rects = placed
    w = cells(width)
    n_pillows = 1 if width < 1.2 else 2
    for k in range(n_pillows):
        u = nightstand + int((k + 0.5) * w / n_pillows) - cells(0.25)
        canvas.paint(to_rect(box, side, off, (u, cells(0.15), u + cells(0.5), cells(0.5))), "cushion", 0.0, 0.7, M["white"])
    if rng.random() < 0.4:  # clothes lying on the bed
        u = nightstand + int(rng.integers(0, max(w - cells(0.5), 1)))
        canvas.paint(to_rect(box, side, off, (u, cells(1.2), u + cells(0.5), cells(1.6))), "clothes", 0.0, 0.62, M["clothes"])
    # Chests of drawers (nightstands) on one or both sides of the bed head.
    for u in ((0, nightstand + w) if rng.random() < 0.7 else ((0,) if rng.random() < 0.5 else (nightstand + w,))):
        part = (u, 1, u + nightstand, 1 + cells(0.4))
        rect = to_rect(box, side, off, part)
        if canvas.free(rect) and inside(rect, box):
            canvas.paint(rect, "chest_of_drawers", 0.0, 0.6, M["wood_light"])
    if rng.random() < 0.6:  # a tall wardrobe
        try_wall(canvas, rng, box, [_box(rng.uniform(1.0, 1.8), 0.6, "cabinet", 2.1, M["wood"])], clear=cells(0.5), tries=15)
    if rng.random() < 0.4:  # a chest of drawers on another wall
        try_wall(canvas, rng, box, [_box(rng.uniform(0.8, 1.2), 0.5, "chest_of_drawers", 0.9, M["wood_light"])], tries=10)
    if rng.random() < 0.3:  # a clothes rail
        try_wall(canvas, rng, box, [_box(rng.uniform(0.8, 1.2), 0.45, "clothes", 1.7, M["clothes"], bottom=0.8)], tries=10)
    if rng.random() < 0.3:  # a desk and chair
        _desk(canvas, rng, box, monitor=rng.random() < 0.4)
    _plants(canvas, rng, box, int(rng.integers(0, 2)))
    _pictures(canvas, rng, box, int(rng.integers(1, 3)))
    _other(canvas, rng, box, int(rng.integers(0, 2)))


def _desk(canvas, rng, box, monitor):
    n, d = cells(rng.uniform(1.0, 1.4)), cells(0.6)
    parts = [((0, 0, n, d), "table", 0.7, 0.75, M["wood_light"])]
    parts += [((0, 0, 1, d), "table", 0.0, 0.75, M["wood_light"]), ((n - 1, 0, n, d), "table", 0.0, 0.75, M["wood_light"])]
    placed = try_wall(canvas, rng, box, parts[:1], clear=cells(0.9), tries=15)
    if placed is None:
        return
    side, off, _ = placed
    for part in parts[1:]:
        canvas.paint(to_rect(box, side, off, part[0]), *part[1:])
    if monitor:
        mw = cells(0.55)
        canvas.paint(to_rect(box, side, off, ((n - mw) // 2, 1, (n - mw) // 2 + mw, 4)), "tv_monitor", 0.75, 1.15, M["screen"])
    seat = chair(M["fabric_grey"])
    # The chair faces the desk: in the desk's frame its back is farthest from the wall.
    ch_u = (n - cells(0.45)) // 2
    for (part, label, bottom, top, mat) in seat:
        u0, v0, u1, v1 = part
        flipped = (ch_u + u0, d + cells(0.6) - v1, ch_u + u1, d + cells(0.6) - v0)
        rect = to_rect(box, side, off, flipped)
        if inside(rect, box):
            canvas.paint(rect, label, bottom, top, mat)


def office(canvas, rng, box, problems):
    _desk(canvas, rng, box, monitor=True)
    if rng.random() < 0.7:
        try_wall(canvas, rng, box, [_box(rng.uniform(0.8, 1.6), 0.35, "other", 2.0, M["wood"])], tries=15)  # bookshelf
    if rng.random() < 0.6:
        try_wall(canvas, rng, box, [_box(0.5, 0.6, "cabinet", 1.3, M["metal"])], tries=10)  # filing cabinet
    if rng.random() < 0.3:
        rect = free_rect_center(canvas, rng, box, 0.8, 0.8, margin_m=0.3)
        if rect:
            canvas.paint(rect, "seating", 0.0, 0.45, M["fabric_grey"])
    _plants(canvas, rng, box, int(rng.integers(1, 3)))
    _pictures(canvas, rng, box, int(rng.integers(1, 3)))


def bathroom(canvas, rng, box, problems):
    # Sink (on a vanity) and the toilet beside it, on the same wall.
    sink_w, toilet_w = cells(0.6), cells(0.45)
    gap = cells(rng.uniform(0.1, 0.3))
    parts = [((0, 0, sink_w, cells(0.45)), "sink", 0.0, 0.85, M["white"]),
             ((sink_w + gap, 0, sink_w + gap + toilet_w, cells(0.25)), "toilet", 0.0, 0.8, M["white"]),
             ((sink_w + gap, cells(0.25), sink_w + gap + toilet_w, cells(0.7)), "toilet", 0.0, 0.42, M["white"])]
    if rng.random() < 0.5:  # mirror the arrangement
        total = sink_w + gap + toilet_w
        parts = [((total - p[0][2], p[0][1], total - p[0][0], p[0][3]),) + p[1:] for p in parts]
    placed = try_wall(canvas, rng, box, parts, clear=cells(0.6))
    if placed is None:
        problems.append("bathroom: no wall for sink and toilet")
        return
    wet = [placed[2][0]]
    # A shower in a corner and/or a bathtub along a wall.
    if rng.random() < 0.65:
        s = cells(rng.uniform(0.8, 1.0))
        shower = [((0, 0, s, s), "shower", 0.0, 0.05, M["floor_tile"]),
                  ((0, s - 1, s, s), "shower", 0.0, 2.0, M["glass"]),
                  ((s - 1, 0, s, s - cells(0.5)), "shower", 0.0, 2.0, M["glass"])]
        for side in rng.permutation(SIDES):
            rects = place(canvas, box, side, 0, shower) or place(canvas, box, side, wall_length(box, side) - s, shower)
            if rects:
                wet.append(rects[0])
                break
    if rng.random() < 0.55 or len(wet) == 1:
        tub = [_box(rng.uniform(1.5, 1.7), 0.75, "bathtub", 0.55, M["white"])]
        placed = try_wall(canvas, rng, box, tub, tries=30)
        if placed:
            wet.append(placed[2][0])
    for _ in range(int(rng.integers(1, 3))):
        _towel_near(canvas, rng, box, wet)
    if rng.random() < 0.5:
        try_wall(canvas, rng, box, [_box(0.5, 0.35, "cabinet", 0.8, M["white"])], tries=10)
    if rng.random() < 0.2:
        try_wall(canvas, rng, box, [_box(0.4, 0.4, "clothes", 0.45, M["clothes"])], tries=10)  # laundry
    _plants(canvas, rng, box, int(rng.random() < 0.25))
    _pictures(canvas, rng, box, int(rng.random() < 0.3))


def gym(canvas, rng, box, problems):
    placed_any = []
    for _ in range(int(rng.integers(2, 4))):
        kind = rng.integers(3)
        if kind == 0:    # treadmill
            parts = [_box(0.8, 1.8, "gym_equipment", 1.3, M["rubber"], v0=1)]
        elif kind == 1:  # weight rack
            parts = [_box(1.2, 0.6, "gym_equipment", 1.8, M["metal"], v0=1)]
        else:            # exercise bike
            parts = [_box(0.5, 1.1, "gym_equipment", 1.1, M["rubber"], v0=1)]
        placed = try_wall(canvas, rng, box, parts, clear=cells(0.5), tries=15)
        if placed:
            placed_any.append(placed)
    if not placed_any:
        problems.append("gym: no place for equipment")
        return
    # Benches (seating) beside the equipment, and a towel hanging nearby.
    for side, off, rects in placed_any:
        length = rects[0][3] - rects[0][1] if side in "NS" else rects[0][2] - rects[0][0]
        bench_w, gap = cells(1.0), cells(0.2)
        for u0 in (length + gap, -gap - bench_w, length + gap + cells(0.3), -gap - bench_w - cells(0.3)):
            if place(canvas, box, side, off, [((u0, 1, u0 + bench_w, 1 + cells(0.4)), "seating", 0.0, 0.45,
                                                 M["fabric_grey"])]):
                break
    if rng.random() < 0.6:
        _towel_near(canvas, rng, box, [p[2][0] for p in placed_any])
    _plants(canvas, rng, box, int(rng.integers(0, 2)))
    _pictures(canvas, rng, box, int(rng.integers(0, 2)))


def corridor(canvas, rng, box, problems):
    if rng.random() < 0.5:
        try_wall(canvas, rng, box, [_box(rng.uniform(0.8, 1.2), 0.3, "cabinet", 1.0, M["wood"])], tries=10)
    if rng.random() < 0.3:
        try_wall(canvas, rng, box, [_box(1.0, 0.35, "seating", 0.45, M["wood"])], tries=10)
    _plants(canvas, rng, box, int(rng.integers(0, 2)))
    _pictures(canvas, rng, box, int(rng.integers(1, 4)))


FURNISH = {"living": living, "kitchen": kitchen, "dining": dining, "bedroom": bedroom,
           "bathroom": bathroom, "office": office, "gym": gym, "corridor": corridor}
FLOORS = {"living": ("floor", "floor_dark"), "kitchen": ("floor_tile",), "dining": ("floor", "floor_dark"),
          "bedroom": ("floor_carpet", "floor"), "bathroom": ("floor_tile",), "office": ("floor_carpet", "floor"),
          "gym": ("floor_rubber",), "corridor": ("floor", "floor_tile")}
