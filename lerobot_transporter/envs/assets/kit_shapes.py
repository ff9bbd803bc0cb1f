"""Generated extruded shapes: the 20 assembling-kits shapes and the towers-of-hanoi disks.

Everything here is made by the project itself (no downloaded assets). A shape is a 2-D
outline with optional holes, in metres, centred so that its rotational symmetry (if any)
is about the origin; it is extruded to a prism centred on z = 0.

Each shape is written as two OBJ files in the asset cache (on demand, atomically):

* ``<name>.obj``: the watertight visual mesh (``meshes.extrude_polygon``).
* ``<name>_col.obj``: the collision mesh, a compound of **convex** prisms, one OBJ object
  (``o`` line) per piece. pybullet convex-hulls a mesh for dynamic bodies, so a concave
  shape (letters, ring, flower, star, heart, a hanoi disk) would otherwise lose its
  notches and holes; for an OBJ with several objects pybullet builds one convex hull per
  object, which reproduces the shape exactly. The pieces come from the outline's
  triangulation, merged greedily into convex polygons (Hertel-Mehlhorn).

The kit shapes (ids 0-19, names and symmetries of Ravens' ``ravens/tasks/assembling_kits.py``) are drawn in "units" of
about 20 across and scaled by ``KIT_SCALE`` = 0.003 m per unit (about 6 cm), 2 cm tall.
Footprints follow the facts' table; deliberate differences: the triangle is equilateral
(side 20 units, so 20 x 17.3, consistent with its 2 pi/3 symmetry) and the star is a
regular five-pointed star (outer radius 10, inner 4.2 units, 19.0 x 18.1), again so that
the symmetry the reward uses is exact. The letter L (footprint not in the facts) is
11 x 18.9 units. Letters are block letters with 4-unit strokes; R and A have counters.

Importing this module imports no simulator; :func:`add_mesh_body` imports pybullet lazily.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import meshes

#: Metres per shape unit (Ravens scales its kit meshes by 0.003).
KIT_SCALE = 0.003
#: Height of a kit object (m) and of a kit hole (m).
KIT_OBJECT_HEIGHT = 0.02
KIT_HOLE_HEIGHT = 0.002

#: Shape names by id (Ravens' ``ravens/tasks/assembling_kits.py``; ids 14-19 are the held-out test shapes).
SHAPE_NAMES = (
    "letter_R", "letter_A", "triangle", "square", "plus", "letter_T", "diamond", "pentagon",
    "rectangle", "flower", "star", "circle", "letter_G", "letter_V", "letter_E", "letter_L",
    "ring", "hexagon", "heart", "letter_M",
)  # fmt: skip
TWO_PI = 2 * math.pi
#: Rotational symmetry (radians) of each shape: 2 pi none, 0 any rotation.
SYMMETRY = (
    TWO_PI, TWO_PI, TWO_PI / 3, math.pi / 2, math.pi / 2, TWO_PI, math.pi, TWO_PI / 5,
    math.pi, math.pi / 2, TWO_PI / 5, 0.0, TWO_PI, TWO_PI, TWO_PI, TWO_PI,
    0.0, TWO_PI / 6, TWO_PI, TWO_PI,
)  # fmt: skip
TRAIN_IDS = tuple(range(14))
TEST_IDS = tuple(range(14, 20))

#: Bump when a generator changes, so stale cache files are never reused.
_VERSION = "1"

# --------------------------------------------------------------------------------------
# Outlines (shape units, y up)
# --------------------------------------------------------------------------------------


def _circle(r: float, n: int = 48, phase: float = 0.0) -> np.ndarray:
    a = phase + np.arange(n) * (TWO_PI / n)
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def _regular(n: int, r: float, phase: float = math.pi / 2) -> np.ndarray:
    return _circle(r, n, phase)


def _star(points: int, r_out: float, r_in: float) -> np.ndarray:
    a = math.pi / 2 + np.arange(2 * points) * (math.pi / points)
    r = np.where(np.arange(2 * points) % 2 == 0, r_out, r_in)
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def _flower(n: int = 96) -> np.ndarray:
    a = np.arange(n) * (TWO_PI / n)
    r = 7.0 + 3.0 * np.cos(4 * a)
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def _heart(n: int = 64) -> np.ndarray:
    t = np.arange(n) * (TWO_PI / n)
    x = 16 * np.sin(t) ** 3
    y = 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    pts = np.stack([x, y], axis=1)
    span = pts.max(axis=0) - pts.min(axis=0)
    return pts * (np.array([19.2, 17.6]) / span)


def _letter_g() -> np.ndarray:
    a, b, w = 7.55, 9.7, 4.0
    outer = [(a * math.cos(t), b * math.sin(t)) for t in np.deg2rad(np.arange(45, 361, 7.5))]
    bar = [(a, 1.5), (0.5, 1.5), (0.5, -2.0)]
    ai, bi = a - w, b - w
    t0 = math.degrees(math.asin(-2.0 / bi)) + 360.0
    inner_t = np.concatenate([[t0], np.arange(330, 44, -7.5)])
    inner = [(ai * math.cos(t), bi * math.sin(t)) for t in np.deg2rad(inner_t)]
    return np.array(outer + bar + inner)


_LETTERS: dict[str, tuple[list, list]] = {
    "letter_R": (
        [(0, 0), (4, 0), (4, 7.5), (6, 7.5), (9.5, 0), (13.5, 0), (9.8, 8.2), (12, 9.5),
         (13.5, 11.5), (13.5, 16), (11.5, 18.9), (0, 18.9)],
        [[(4, 11), (9.5, 11), (9.5, 15.4), (4, 15.4)]],
    ),
    "letter_A": (
        [(0, 0), (4.2, 0), (5.4, 4), (11.2, 4), (12.4, 0), (16.6, 0), (10.3, 19), (6.3, 19)],
        [[(6.6, 7.5), (10, 7.5), (8.3, 13)]],
    ),
    "letter_T": ([(0, 20), (0, 16), (8, 16), (8, 0), (12, 0), (12, 16), (20, 16), (20, 20)], []),
    "letter_V": ([(0, 18.9), (6, 0), (9.7, 0), (15.7, 18.9), (11.6, 18.9), (7.85, 5.5), (4.1, 18.9)], []),
    "letter_E": (
        [(0, 0), (10.7, 0), (10.7, 3.8), (4, 3.8), (4, 7.6), (9, 7.6), (9, 11.3), (4, 11.3),
         (4, 15.1), (10.7, 15.1), (10.7, 18.9), (0, 18.9)],
        [],
    ),
    "letter_L": ([(0, 0), (11, 0), (11, 4), (4, 4), (4, 18.9), (0, 18.9)], []),
    "letter_M": (
        [(0, 0), (4, 0), (4, 11.5), (7.5, 4), (10.5, 4), (14, 11.5), (14, 0), (18, 0), (18, 18.9),
         (14, 18.9), (9, 8.5), (4, 18.9), (0, 18.9)],
        [],
    ),
}  # fmt: skip


def shape_outline_units(shape_id: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """(outline, holes) of kit shape ``shape_id`` in shape units, centred as described."""
    name = SHAPE_NAMES[shape_id]
    holes: list[np.ndarray] = []
    if name in _LETTERS:
        outline, hs = _LETTERS[name]
        outline = np.asarray(outline, dtype=np.float64)
        holes = [np.asarray(h, dtype=np.float64) for h in hs]
    elif name == "letter_G":
        outline = _letter_g()
    elif name == "triangle":
        outline = _regular(3, 20 / math.sqrt(3))
    elif name == "square":
        outline = np.array([(-10, -10), (10, -10), (10, 10), (-10, 10)], dtype=np.float64)
    elif name == "plus":
        outline = np.array(
            [(-3, -10), (3, -10), (3, -3), (10, -3), (10, 3), (3, 3), (3, 10), (-3, 10), (-3, 3),
             (-10, 3), (-10, -3), (-3, -3)], dtype=np.float64,
        )  # fmt: skip
    elif name == "diamond":
        outline = np.array([(-12.5, 0), (0, -10), (12.5, 0), (0, 10)], dtype=np.float64)
    elif name == "pentagon":
        outline = _regular(5, 10.0)
    elif name == "rectangle":
        outline = np.array([(-12.5, -7.5), (12.5, -7.5), (12.5, 7.5), (-12.5, 7.5)], dtype=np.float64)
    elif name == "flower":
        outline = _flower()
    elif name == "star":
        outline = _star(5, 10.0, 4.2)
    elif name == "circle":
        outline = _circle(10.0)
    elif name == "ring":
        outline = _circle(10.0)
        holes = [_circle(4.23)]
    elif name == "hexagon":
        outline = _regular(6, 10.0)
    elif name == "heart":
        outline = _heart()
    else:  # pragma: no cover - every id is listed above
        raise ValueError(f"shape_id: unknown {shape_id}")
    if SYMMETRY[shape_id] == TWO_PI:  # asymmetric: centre on the bounding box
        centre = (outline.min(axis=0) + outline.max(axis=0)) / 2
        outline = outline - centre
        holes = [h - centre for h in holes]
    return outline, holes


def shape_outline(shape_id: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """(outline, holes) of kit shape ``shape_id`` in metres."""
    outline, holes = shape_outline_units(shape_id)
    return outline * KIT_SCALE, [h * KIT_SCALE for h in holes]


def annulus_outline(outer_radius: float, inner_radius: float, segments: int = 32):
    """(outline, [hole]) of an annulus (m); both circles share their vertex angles."""
    return _circle(outer_radius, segments), [_circle(inner_radius, segments)]


# --------------------------------------------------------------------------------------
# Convex decomposition (triangulation + greedy Hertel-Mehlhorn merge)
# --------------------------------------------------------------------------------------


def _is_convex(poly: np.ndarray, eps: float) -> bool:
    n = len(poly)
    for k in range(n):
        a, b, c = poly[k - 1], poly[k], poly[(k + 1) % n]
        if (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) < -eps:
            return False
    return True


def convex_parts(outline, holes: Sequence = (), eps: float = 1e-12) -> list[np.ndarray]:
    """Split a polygon with holes into convex polygons (each an (K, 2) CCW loop).

    Their union is the polygon and they do not overlap.
    """
    points, tris = meshes.triangulate_polygon(outline, holes)
    polys: list[list[int]] = []
    for t in tris.tolist():
        a, b, c = points[t]
        if abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) > 1e-14:
            polys.append(list(t))
    merged = True
    while merged:
        merged = False
        # edge (u, v) -> polygon index, for directed edges
        owner = {}
        for pi, poly in enumerate(polys):
            for k in range(len(poly)):
                owner[(poly[k], poly[(k + 1) % len(poly)])] = pi
        # Try the longest shared edges first: fewer, fatter pieces.
        shared = []
        for (u, v), pa in owner.items():
            pb = owner.get((v, u))
            if pb is not None and pa < pb:
                shared.append((float(np.hypot(*(points[u] - points[v]))), u, v, pa, pb))
        shared.sort(reverse=True)
        for _, u, v, pa, pb in shared:
            A, B = polys[pa], polys[pb]
            ia = A.index(v)  # A runs ... u, v ...
            ib = B.index(u)  # B runs ... v, u ...
            cand = A[ia:] + A[:ia]  # starts at v, ends at u
            rest = B[ib:] + B[:ib]  # starts at u, ends at v
            cand = cand + rest[1:-1]
            if len(set(cand)) != len(cand):
                continue
            if _is_convex(points[cand], eps):
                polys[pa] = cand
                polys.pop(pb)
                merged = True
                break
    return [points[p] for p in polys]


# --------------------------------------------------------------------------------------
# Meshes and files
# --------------------------------------------------------------------------------------


def _centre_z(mesh: meshes.Mesh, height: float) -> meshes.Mesh:
    verts, faces = mesh
    return verts - np.array([0.0, 0.0, height / 2]), faces


def solid_mesh(outline, holes, height: float) -> meshes.Mesh:
    """Watertight prism over the polygon, z in [-h/2, h/2]."""
    return _centre_z(meshes.extrude_polygon(outline, height, holes), height)


def part_meshes(outline, holes, height: float) -> list[meshes.Mesh]:
    """The convex pieces as watertight prisms, z in [-h/2, h/2]."""
    return [_centre_z(meshes.extrude_polygon(p, height), height) for p in convex_parts(outline, holes)]


def write_parts_obj(path, parts: Sequence[meshes.Mesh]) -> Path:
    """Write meshes as one OBJ with one object per mesh (atomically)."""
    path = Path(path)
    lines = ["# generated by lerobot_transporter.envs.assets.kit_shapes (convex pieces)"]
    off = 0
    for k, (verts, faces) in enumerate(parts):
        lines.append(f"o part{k}")
        lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(verts).tolist()]
        lines += [f"f {a + off + 1} {b + off + 1} {c + off + 1}" for a, b, c in np.asarray(faces).tolist()]
        off += len(verts)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def cache_dir() -> Path:
    """Folder of the generated meshes: ``kit_shapes/`` under the shared asset root.

    The root comes from ``assets.ensure_assets()`` (created first, so the shared cache
    never sees a root without its manifest); files are added on demand, atomically.
    """
    from . import ensure_assets

    return ensure_assets() / "kit_shapes"


def _files(key: str, outline, holes, height: float, folder: Path | None = None) -> tuple[Path, Path]:
    digest = hashlib.sha1(
        repr((_VERSION, np.round(outline, 9).tolist(), [np.round(h, 9).tolist() for h in holes], height)).encode()
    ).hexdigest()[:10]
    folder = cache_dir() if folder is None else Path(folder)
    vis = folder / f"{key}_{digest}.obj"
    col = folder / f"{key}_{digest}_col.obj"
    if not vis.exists():
        meshes.write_obj(vis, *solid_mesh(outline, holes, height), name=key)
    if not col.exists():
        write_parts_obj(col, part_meshes(outline, holes, height))
    return vis, col


def generate(root) -> None:
    """Write every kit shape (object and hole heights) and hanoi disk under ``root``.

    The ``generate(root)`` hook of the shared asset cache: listing ``"kit_shapes"`` in
    ``assets.GENERATORS`` pre-generates these files; without it they are made on demand.
    """
    folder = Path(root) / "kit_shapes"
    for shape_id in range(len(SHAPE_NAMES)):
        for height in (KIT_OBJECT_HEIGHT, KIT_HOLE_HEIGHT):
            outline, holes = shape_outline(shape_id)
            _files(_kit_key(shape_id, height), outline, holes, height, folder)
    for radius in (0.030, 0.035, 0.040):
        outline, holes = annulus_outline(radius, 0.015)
        _files(_annulus_key(radius, 0.015), outline, holes, 0.01, folder)


def _kit_key(shape_id: int, height: float) -> str:
    return f"kit{shape_id:02d}_{SHAPE_NAMES[shape_id]}_{int(round(height * 1e4))}"


def _annulus_key(outer_radius: float, inner_radius: float) -> str:
    return f"annulus_{int(round(outer_radius * 1e4))}_{int(round(inner_radius * 1e4))}"


def kit_shape_files(shape_id: int, height: float) -> tuple[Path, Path, np.ndarray]:
    """(visual OBJ, collision OBJ, bounding-box size m) of kit shape ``shape_id``."""
    outline, holes = shape_outline(shape_id)
    vis, col = _files(_kit_key(shape_id, height), outline, holes, height)
    size = np.array([*(outline.max(axis=0) - outline.min(axis=0)), height])
    return vis, col, size


def annulus_files(outer_radius: float, inner_radius: float, height: float, segments: int = 32):
    """(visual OBJ, collision OBJ, size m) of an annulus (a hanoi disk)."""
    outline, holes = annulus_outline(outer_radius, inner_radius, segments)
    vis, col = _files(_annulus_key(outer_radius, inner_radius), outline, holes, height)
    return vis, col, np.array([2 * outer_radius, 2 * outer_radius, height])


def annulus_boxes(outer_radius: float, inner_radius: float, height: float, count: int = 12, z: float = 0.0):
    """A ring of ``count`` boxes approximating an annulus, as (size, position, quaternion).

    Box k is centred at the mid radius at angle 2 pi k / count (height ``z``), radially ``outer - inner``
    deep and ``2 outer tan(pi / count)`` long, so neighbours meet at the outer edge and
    the union lies between the inner and outer regular ``count``-gons. Box collisions are
    far cheaper than convex-hull pieces for bodies resting on each other (hanoi disks).
    """
    mid = (outer_radius + inner_radius) / 2
    size = (outer_radius - inner_radius, 2 * outer_radius * math.tan(math.pi / count), height)
    out = []
    for k in range(count):
        a = 2 * math.pi * k / count
        quat = (0.0, 0.0, math.sin(a / 2), math.cos(a / 2))
        out.append((size, (mid * math.cos(a), mid * math.sin(a), z), quat))
    return out


# --------------------------------------------------------------------------------------
# Bodies
# --------------------------------------------------------------------------------------


def add_mesh_body(
    world,
    visual_obj,
    collision_obj,
    pose,
    rgba,
    size,
    mass: float = 0.1,
    friction: float = 0.5,
    category: str = "rigid",
    name: str = "",
    collision_boxes=None,
) -> int:
    """Add a body with a visual mesh and a (compound, convex-piece) collision mesh.

    ``collision_boxes`` (a list of (size, position, quaternion) in the body frame) replaces
    the collision mesh by boxes; with neither, the body is visual only (no collision). The
    body is registered in ``world.bodies`` like ``World.add_mesh`` does.
    """
    from ..world import Part

    collision = collision_obj
    if collision_boxes is not None:
        collision = [Part("box", size=tuple(size), position=tuple(pos), quaternion=tuple(q))
                     for size, pos, q in collision_boxes]
    return world.add_parts(pose, size, visual=visual_obj, collision=collision, rgba=rgba, mass=mass,
                           friction=friction, category=category, name=name)
