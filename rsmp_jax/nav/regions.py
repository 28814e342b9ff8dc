"""Ground-truth labels of the three perception models, from the building's geometry.

Poses are (x, y, yaw) in world metres / radians. Three label sets (the paper's section 2.2.1):

- PRM, semantic regions (Eq. 1): each room's two aisles and the corridor segments, N_Sem = sum n_i
  + n_Corr = 9 for four rooms and one corridor. `semantic_region(b, xy)` -> index into
  `prm_names(b)` or -1 (outside). A room point belongs to the aisle whose centre line is nearer;
  the doorway belongs to aisle A.
- 3RM, rotation recognition regions (Eqs. 6-8): at each door (building.connections: the rooms',
  then a T junction's branch, which is a door without a leaf) RR_k1 (entering while travelling
  along the host segment's direction, "from the left side"), RR_k2 (travelling against it) and
  RR_k3 (exiting, facing the host), all centred on the host's centre line at the door axis; at each
  corner (a room's L, then a corridor bend) L_k1 (end of the first lane, turning into the second)
  and L_k2 (the second lane, turning back) (n_Rot^i = 3 n_T + 2 n_L = 2). N'_Rot = sum n_Rot^i
  + 3 n + 1 = 21 for the paper's building with the non-recognition class "none" last. A pose is in a region when its position lies in a window around the region's centre
  (from `before` m behind to `after` m ahead along the region's heading, within `lateral` m of
  it) and its yaw within `yaw_tol` of that heading.
- SRM, the nine pose states of Table 1: position P{R,C,L} and orientation O{R,C,L} relative to the
  centre line of the lane the robot walks (corridor, aisle, or the door axis, which is aisle A's
  centre line extended to the corridor centre). The lane and its direction of travel are those
  whose direction is nearest the robot's yaw; undefined (-1) beyond `max_heading` or off the lane,
  except beside a door axis in the corridor (`door_approaches`), where it is the side of the axis.
  Offset e > 0 means the robot is left of the centre line (facing along the travel direction),
  heading error > 0 means it is turned left (counter-clockwise).
"""

from dataclasses import dataclass

import numpy as np

from rsmp_jax.nav.building import Building, Lane, connections, lanes

SRM_NAMES = tuple(f"P{p}O{o}" for p in ("L", "C", "R") for o in ("R", "C", "L"))  # Table 2 order (1..9)
NONE = "none"


def mirror_state(state):
    """SRM state ids (any shape; -1 = undefined stays -1) of the left-right mirrored views:
    P{L,C,R}O{R,C,L} -> P{R,C,L}O{L,C,R}, i.e. id 3 p + o -> 3 (2 - p) + (2 - o) = 8 - id."""
    state = np.asarray(state)
    return np.where(state >= 0, len(SRM_NAMES) - 1 - state, state)


@dataclass(frozen=True)
class RotationRegion:
    name: str
    centre: tuple        # world xy, m
    heading: float       # travel direction the robot must face, rad
    turn: int            # +1 turn left (+pi/2), -1 turn right, 0 = chosen by the plan (exits)
    src: str             # semantic region it is entered from
    dst: str             # semantic region the turn leads into


@dataclass(frozen=True)
class Tolerances:
    before: float = 0.35
    after: float = 0.10
    lateral: float = 0.35
    yaw_tol: float = np.deg2rad(25.0)
    position_frac: float = 0.25          # |e| <= frac * half width is "centre"
    orientation: float = np.deg2rad(8.0)  # |heading error| <= this is "centre"
    max_heading: float = np.deg2rad(45.0)


def wrap(angle):
    """Angle(s) wrapped into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def prm_names(b: Building) -> tuple:
    """Each room's aisles A and B in room order, then the corridor segments."""
    return tuple(n for r in b.rooms for n in (r.aisle_a.name, r.aisle_b.name)) + tuple(c.lane.name for c in b.corridors)


def _heading(v) -> float:
    return float(np.arctan2(v[1], v[0]))


def rotation_regions(b: Building) -> tuple:
    """The N_Rot rotation recognition regions (building.connections): doors first (RR_k1, RR_k2,
    RR_k3 per door: rooms, then corridor branches), then corners (L_k1, L_k2: rooms, then bends)."""
    doors, corners = [], []
    sign = lambda u, v: int(np.sign(u[0] * v[1] - u[1] * v[0]))
    door_list, corner_list = connections(b)
    for k, d in enumerate(door_list, 1):
        h = _heading(d.host.direction())
        doors += [
            RotationRegion(f"RR{k}1", d.lane.start, h, int(d.side), d.host.name, d.lane.name),
            RotationRegion(f"RR{k}2", d.lane.start, float(wrap(h + np.pi)), -int(d.side), d.host.name, d.lane.name),
            RotationRegion(f"RR{k}3", d.lane.start, _heading(-d.lane.direction()), 0, d.lane.name, d.host.name),
        ]
    for k, (a, bb) in enumerate(corner_list, 1):
        da, db = a.direction(), bb.direction()
        corners += [
            RotationRegion(f"L{k}1", a.end, _heading(da), sign(da, db), a.name, bb.name),
            RotationRegion(f"L{k}2", a.end, _heading(-db), sign(-db, -da), bb.name, a.name),
        ]
    return tuple(doors + corners)


def rrm_names(b: Building) -> tuple:
    return tuple(r.name for r in rotation_regions(b)) + (NONE,)


def _segment_distance(lane: Lane, xy: np.ndarray) -> np.ndarray:
    p0, d = np.asarray(lane.start), lane.direction()
    t = np.clip((xy - p0) @ d, 0.0, lane.length())
    return np.linalg.norm(xy - (p0 + t[..., None] * d), axis=-1)


def _inside(rect, xy) -> np.ndarray:
    x0, y0, x1, y1 = rect
    return (xy[..., 0] >= x0) & (xy[..., 0] < x1) & (xy[..., 1] >= y0) & (xy[..., 1] < y1)


def semantic_region(b: Building, xy) -> np.ndarray:
    """(..., 2) world xy -> (...,) int index into prm_names(b), -1 outside every region. A corridor
    floor wins over a room's (its doorway belongs to aisle A), an earlier segment's over a later
    one's (the corner square of a bend and a branch's mouth belong to the parent segment)."""
    xy = np.asarray(xy, np.float64)
    out = np.full(xy.shape[:-1], -1, np.int64)
    for k, r in enumerate(b.rooms):
        inside = _inside(r.interior, xy) | _inside(r.doorway, xy)
        nearer_b = _segment_distance(r.aisle_b, xy) <= _segment_distance(r.aisle_a, xy) + 1e-9  # ties (the corner pocket): B
        out = np.where(inside, 2 * k + nearer_b.astype(np.int64), out)
    for k in reversed(range(len(b.corridors))):
        out = np.where(_inside(b.corridors[k].floor, xy), 2 * len(b.rooms) + k, out)
    return out


def rotation_region(b: Building, poses, tol: Tolerances = Tolerances()) -> np.ndarray:
    """(..., 3) poses -> (...,) int index into rrm_names(b); the last index is "none"."""
    poses = np.asarray(poses, np.float64)
    regions = rotation_regions(b)
    out = np.full(poses.shape[:-1], len(regions), np.int64)
    for k, reg in enumerate(regions):
        h = np.array([np.cos(reg.heading), np.sin(reg.heading)])
        rel = poses[..., :2] - np.asarray(reg.centre)
        along = rel @ h
        lateral = rel[..., 0] * -h[1] + rel[..., 1] * h[0]
        hit = ((along >= -tol.before) & (along <= tol.after) & (np.abs(lateral) <= tol.lateral)
               & (np.abs(wrap(poses[..., 2] - reg.heading)) <= tol.yaw_tol))
        out = np.where(hit & (out == len(regions)), k, out)
    return out


def lane_frame(lane: Lane, pose, reverse: bool):
    """Offset e (m, + = left of the centre line) and heading error (rad, + = turned left) of a pose
    relative to `lane` travelled forwards (or backwards when `reverse`)."""
    d = lane.direction() * (-1.0 if reverse else 1.0)
    rel = np.asarray(pose[:2]) - np.asarray(lane.start)
    e = -d[1] * rel[0] + d[0] * rel[1]
    return float(e), float(wrap(pose[2] - np.arctan2(d[1], d[0])))


def door_approaches(b: Building) -> tuple:
    """Per door (building.connections), (its lane, rect, reach): the host corridor's part of the
    door axis widened to the host's half width (the reach) either side. A robot that turned towards
    a door too early or too late stands here beside the axis, off the lane's strip; its SRM state
    is still its side of the door axis (the lane's thresholds), so Table 2's lateral move brings it
    onto the axis before the doorway."""
    out = []
    for d in connections(b)[0]:
        hw = d.host.half_width
        x, y = d.lane.start
        out.append((d.lane, (x - hw, y - hw, x + hw, y + hw), hw))
    return tuple(out)


def _nearest_heading_frame(strips, pose, max_heading):
    """strips: (lane, rect, reach) candidates. Among those whose rect holds the pose, the lane and
    direction nearest the pose's yaw (within max_heading) -> (lane, e, phi), or None when there is
    none or its offset |e| exceeds its reach."""
    best, best_err = None, max_heading
    for lane, rect, reach in strips:
        if not _inside(rect, pose[:2]):
            continue
        for reverse in (False, True):
            e, phi = lane_frame(lane, pose, reverse)
            if abs(phi) <= best_err:
                best, best_err = (lane, e, phi, reach), abs(phi)
    return None if best is None or abs(best[1]) > best[3] else best[:3]


def pose_state(b: Building, pose, tol: Tolerances = Tolerances()) -> int:
    """(3,) pose -> index into SRM_NAMES, or -1 where no lane state is defined."""
    pose = np.asarray(pose, np.float64)
    best = _nearest_heading_frame([(lane, lane.rect(), lane.half_width) for lane in lanes(b)], pose, tol.max_heading)
    if best is None:  # beside a door axis in the corridor (a turn started early or late)?
        best = _nearest_heading_frame(door_approaches(b), pose, tol.max_heading)
    if best is None:
        return -1
    lane, e, phi = best
    t = tol.position_frac * lane.half_width
    pos = "L" if e > t else ("R" if e < -t else "C")
    ori = "L" if phi > tol.orientation else ("R" if phi < -tol.orientation else "C")
    return SRM_NAMES.index(f"P{pos}O{ori}")


def near_bin_edge(b: Building, poses, dxy: float = 0.05, dyaw: float = np.deg2rad(3.0), tol: Tolerances = Tolerances()) -> np.ndarray:
    """(N, 3) poses -> (N,) bool: the SRM state changes when the pose moves `dxy` m along x or y
    or turns by `dyaw` rad (either way), i.e. the pose lies near a bin edge of Table 1."""
    poses = np.asarray(poses, np.float64)
    shifts = [(dxy, 0, 0), (-dxy, 0, 0), (0, dxy, 0), (0, -dxy, 0), (0, 0, dyaw), (0, 0, -dyaw)]
    states = lambda ps: np.array([pose_state(b, p, tol) for p in ps])
    base = states(poses)
    return np.any([states(poses + np.array(s)) != base for s in shifts], axis=0)
