"""The semantic topology of section 2.2.2 (Figure 8) and the path with the fewest semantic regions.

Nodes are the semantic regions (PRM classes), edges the rotation recognition regions (3RM classes)
that connect them: at door k RR_k3 leads from the door's region (a room's aisle A, or a corridor
branch) into its host corridor segment, RR_k1 and RR_k2 from the host into the door's region (two
parallel edges, by the direction of travel); at corner k L_k1 leads from the first lane to the
second and L_k2 back. The graph is built from prior knowledge of the building only (which room is
where along which corridor), never from the robot's pose.

The same graph comes from a building/topology file (JSON, `load_topology`; a built-in building's
own file is `topology_json(building_spec(b))`, written by `rsmp nav topology`):

    {"corridors": ["C1", "C2"],                 # the corridor segments ("corridor": "C" for just one)
     "regions": ["R1A", "R1B", ..., "C1", "C2"],  # the semantic regions = the PRM classes, in class order
     "doors": [{"room": "R1A", "corridor": "C1", "along_m": 12.3, "side": "right"}, ...],
     "corners": [{"from": "R1A", "to": "R1B", "turn": "left"}, {"from": "C1", "to": "C2", "turn": "right"}, ...]}

`doors` in 3RM class order (door k gives RR{k}1, RR{k}2, RR{k}3): "room" is the region the door
opens into (a room's first aisle, or another corridor segment for a T junction: a door without a
leaf), "corridor" the segment it opens from (optional with one corridor), "along_m" the door's
position along that segment (metres from the segment's start: only their order matters), "side"
which side of the segment it is on when walking towards larger along_m. `corners` (corner k gives
L{k}1 from -> to and L{k}2 back) say which way the robot turns at the end of region "from" into
region "to" (a room's aisles, or a corridor bend: "to" starts where "from" ends). A region is
walked from where it was entered: a door's region from its door, a corner's "to" from the corner,
towards a corner's "from" end; along_m orders the doors of a corridor. With the paper's 3RM
classes (rrm_names) the file's regions are exactly the heads' class names.

A `Plan` is the list of `Leg`s the robot executes: walk the lane of `region` until one of the
rotation regions in `expect` is recognised, then turn by `turn` (+1 left, -1 right, pi/2 each; a
dict from expected region name to its turn). The last leg has no expected region: walk until the
PRM recognises the goal region.
"""

import json
import math
from collections import deque
from dataclasses import dataclass

from rsmp_jax.errors import UserError
from rsmp_jax.nav.building import Building, connections
from rsmp_jax.nav.regions import NONE, prm_names

START, END = -math.inf, math.inf  # positions of a lane's start and end, beyond every door along it


@dataclass(frozen=True)
class Graph:
    nodes: tuple                 # semantic region names
    edges: tuple                 # (src, dst, rotation region name)
    corridors: tuple             # the corridor segments among the nodes
    at: dict                     # rotation region name -> {region: position of the connection along that region's lane}
    rotation: dict               # rotation region name -> (heading rad relative to the lane walked: 0 = towards larger
                                 # positions, turn +1 left / -1 right / 0 exit)


@dataclass(frozen=True)
class Leg:
    region: str
    expect: dict                 # rotation region name -> turn (+1 left / -1 right); empty on the last leg


@dataclass(frozen=True)
class Plan:
    regions: tuple               # semantic regions visited, start first, goal last
    legs: tuple


def building_spec(b: Building) -> dict:
    """A built building's topology as the file's dict (building.connections)."""
    side = lambda s: "left" if s > 0 else "right"
    doors, corners = connections(b)
    cross = lambda u, v: u[0] * v[1] - u[1] * v[0]
    out = {"corridors": [c.lane.name for c in b.corridors], "regions": list(prm_names(b)),
           "doors": [{"room": d.lane.name, "corridor": d.host.name, "along_m": round(float(d.along), 3), "side": side(d.side)}
                     for d in doors],
           "corners": [{"from": a.name, "to": c.name, "turn": side(cross(a.direction(), c.direction()))} for a, c in corners]}
    return out


def build_graph(b: Building) -> Graph:
    return graph_from_spec(building_spec(b), "building")


SIDES = {"left": 1, "right": -1}
TURNS = {"left": 1, "right": -1}


def graph_from_spec(spec: dict, where: str = "topology") -> Graph:
    """A topology dict (the file format above) -> Graph; a bad key or value is a UserError naming it."""
    def get(obj, key, ctx, kind=str):
        """obj[key], a `kind` (str: a name; float: a finite number; list: of names; None: anything)."""
        if not isinstance(obj, dict) or key not in obj:
            raise UserError(f"{where}: {ctx} needs key {key!r}")
        value, name = obj[key], key if ctx == "the file" else f"{ctx}.{key}"
        if kind is None:
            return value
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise UserError(f"{where}: {name} must be a finite number (metres), got {value!r}")
            return float(value)
        if kind is list:
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise UserError(f"{where}: {name} must be a list of region names, got {value!r}")
            return value
        if not isinstance(value, str):
            raise UserError(f"{where}: {name} must be a name (a string), got {value!r}")
        return value

    if isinstance(spec, dict) and "corridors" not in spec and "corridor" in spec:
        spec = dict(spec, corridors=[spec["corridor"]])
    corridors, nodes = get(spec, "corridors", "the file", list), get(spec, "regions", "the file", list)
    if len(set(nodes)) < len(nodes):
        raise UserError(f"{where}: regions {nodes} name a region twice")
    for key in ("doors", "corners"):
        if not isinstance(spec.get(key, []), list) or not all(isinstance(d, dict) for d in spec.get(key, [])):
            raise UserError(f"{where}: {key} must be a list of objects, got {spec.get(key)!r}")
    if not corridors or any(c not in nodes for c in corridors):
        raise UserError(f"{where}: the corridors {corridors} must be regions of {nodes}")
    edges, at, rotation = [], {}, {}
    for k, door in enumerate(get(spec, "doors", "the file", None), 1):
        ctx = f"doors[{k - 1}]"
        room, side = get(door, "room", ctx), get(door, "side", ctx)
        host = get({"corridor": corridors[0], **door}, "corridor", ctx) if len(corridors) == 1 else get(door, "corridor", ctx)
        if host not in corridors:
            raise UserError(f"{where}: {ctx}.corridor {host!r} is not one of the corridors {corridors}")
        if room not in nodes or room == host:
            raise UserError(f"{where}: {ctx}.room {room!r} is not a region of {nodes} other than its corridor")
        if side not in SIDES:
            raise UserError(f"{where}: {ctx}.side {side!r} must be 'left' or 'right'")
        along, s = get(door, "along_m", ctx, float), SIDES[side]
        for j, (src, dst, heading, turn) in enumerate(((host, room, 0.0, s), (host, room, math.pi, -s),
                                                        (room, host, -s * math.pi / 2, 0)), 1):
            edges.append((src, dst, f"RR{k}{j}"))
            rotation[f"RR{k}{j}"] = (heading, turn)
            at[f"RR{k}{j}"] = {host: along, room: START}
    for k, corner in enumerate(spec.get("corners", []), 1):
        src, dst, turn = (get(corner, key, f"corners[{k - 1}]") for key in ("from", "to", "turn"))
        for name in (src, dst):
            if name not in nodes:
                raise UserError(f"{where}: corners[{k - 1}] region {name!r} is not a region of {nodes}")
        if turn not in TURNS:
            raise UserError(f"{where}: corners[{k - 1}].turn {turn!r} must be 'left' or 'right'")
        edges += [(src, dst, f"L{k}1"), (dst, src, f"L{k}2")]
        rotation[f"L{k}1"], rotation[f"L{k}2"] = (0.0, TURNS[turn]), (math.pi, -TURNS[turn])
        at[f"L{k}1"] = at[f"L{k}2"] = {src: END, dst: START}
    return Graph(tuple(nodes), tuple(edges), tuple(corridors), at, rotation)


def load_topology(path: str) -> Graph:
    """A user's building/topology JSON file -> Graph (see the module docstring)."""
    try:
        with open(path) as f:
            spec = json.load(f)
    except (OSError, ValueError, RecursionError) as err:
        raise UserError(f"{path}: not a readable topology JSON file ({err})") from None
    return graph_from_spec(spec, path)


def topology_json(spec: dict) -> str:
    """A topology dict (building_spec) -> the file's text."""
    return json.dumps(spec, indent=1) + "\n"


def rrm_class_names(g: Graph) -> tuple:
    """The 3RM classes a graph implies: its rotation regions in order, then "none"."""
    return tuple(name for _, _, name in g.edges if name.startswith("RR")) + \
        tuple(name for _, _, name in g.edges if name.startswith("L")) + (NONE,)


def fewest_regions_path(g: Graph, start: str, goal: str) -> tuple:
    """Breadth-first search: the node sequence from start to goal through the fewest regions."""
    for name in (start, goal):
        if name not in g.nodes:
            raise UserError(f"task: unknown region {name!r} (known: {', '.join(g.nodes)})")
    parent, queue = {start: None}, deque([start])
    while queue:
        node = queue.popleft()
        if node == goal:
            break
        for src, dst, _ in g.edges:
            if src == node and dst not in parent:
                parent[dst] = node
                queue.append(dst)
    if goal not in parent:
        raise UserError(f"task: no path from {start} to {goal}")
    path, node = [], goal
    while node is not None:
        path.append(node)
        node = parent[node]
    return tuple(reversed(path))


def make_plan(g: Graph, start: str, goal: str) -> Plan:
    """Regions and legs from start to goal. A leg walks its region from the connection it came in
    by towards the one it leaves by (their positions along the region, Graph.at). Leaving a
    door's region into its corridor, the exit turn points along the corridor towards the next
    connection; entering a door from its corridor, only the entrance region of that travel
    direction is expected (both, when the robot starts in the corridor and its direction is
    unknown)."""
    path = fewest_regions_path(g, start, goal)
    between = lambda a, b: [name for s, d, name in g.edges if (s, d) == (a, b)]
    legs = []
    for i, (src, dst) in enumerate(zip(path[:-1], path[1:])):
        names = between(src, dst)
        if names[0].startswith("RR") and names[0].endswith("3"):  # leaving a door's region: turn along the corridor
            (name,) = names
            if i + 2 >= len(path):
                raise UserError(f"task: goal {goal} is a corridor; give a room region as the goal")
            ahead = between(dst, path[i + 2])[0]
            forwards = g.at[ahead][dst] > g.at[name][dst]
            exit_heading = g.rotation[name][0]  # +pi/2: facing the corridor's left normal, -pi/2: its right
            turn = -1 if (exit_heading > 0) == forwards else 1
            legs.append(Leg(src, {name: turn}))
            continue
        if len(names) > 1 and i > 0:  # a door from its corridor: the entrance of the travel direction
            came = between(path[i - 1], src)[0]
            forwards = g.at[names[0]][src] > g.at[came][src]
            names = [n for n in names if (g.rotation[n][0] == 0.0) == forwards]
        legs.append(Leg(src, {n: g.rotation[n][1] for n in names}))
    legs.append(Leg(goal, {}))
    return Plan(path, tuple(legs))
