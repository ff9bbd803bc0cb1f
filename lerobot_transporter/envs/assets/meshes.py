"""Watertight triangle meshes and a small OBJ writer. Pure numpy, no simulator.

A mesh is a pair ``(verts, faces)``: ``verts`` float64 (N, 3) in metres, ``faces`` int64
(M, 3) of vertex indices. Every mesh made here is closed (each edge is shared by exactly
two faces, used once in each direction) and its faces wind counter-clockwise seen from
outside, so the right-hand normal of every face points out of the solid.

Builders: :func:`cylinder` (also a frustum with ``radius_top``), :func:`box` and
:func:`extrude_polygon` (a prism over any simple polygon with holes, e.g. kit shapes such
as letters and rings). Helpers: :func:`transform`, :func:`merge`, :func:`write_obj`, and
checks used by the tests (:func:`is_watertight`, :func:`signed_volume`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray]

# --------------------------------------------------------------------------------------
# Primitive solids
# --------------------------------------------------------------------------------------


def cylinder(radius: float, length: float, segments: int = 32, radius_top: float | None = None) -> Mesh:
    """A closed cylinder (or frustum) along +z, centred on the origin: z in [-L/2, L/2].

    ``radius`` is the bottom radius and ``radius_top`` (default ``radius``) the top one, in
    metres. ``segments`` is the number of sides of the polygonal cross-section.
    """
    if segments < 3:
        raise ValueError(f"cylinder: segments must be >= 3, got {segments}")
    rt = radius if radius_top is None else radius_top
    if radius <= 0 or rt <= 0 or length <= 0:
        raise ValueError(f"cylinder: radius {radius}, radius_top {rt}, length {length} must be > 0")
    ang = np.arange(segments) * (2 * math.pi / segments)
    c, s = np.cos(ang), np.sin(ang)
    h = length / 2
    bottom = np.stack([radius * c, radius * s, np.full(segments, -h)], axis=1)
    top = np.stack([rt * c, rt * s, np.full(segments, h)], axis=1)
    verts = np.concatenate([bottom, top, [[0.0, 0.0, -h], [0.0, 0.0, h]]])
    n = segments
    i = np.arange(n)
    j = (i + 1) % n
    cb, ct = 2 * n, 2 * n + 1
    faces = np.concatenate(
        [
            np.stack([i, j, j + n], axis=1),  # side, lower triangle
            np.stack([i, j + n, i + n], axis=1),  # side, upper triangle
            np.stack([np.full(n, cb), j, i], axis=1),  # bottom cap, normal -z
            np.stack([np.full(n, ct), i + n, j + n], axis=1),  # top cap, normal +z
        ]
    )
    return verts, faces.astype(np.int64)


def box(size: Sequence[float]) -> Mesh:
    """A closed axis-aligned box of ``size`` (sx, sy, sz) metres centred on the origin."""
    sx, sy, sz = (float(v) / 2 for v in size)
    if min(sx, sy, sz) <= 0:
        raise ValueError(f"box: every size must be > 0, got {tuple(size)}")
    verts = np.array(
        [[x, y, z] for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)], dtype=np.float64
    )
    # Index = 4*z + 2*y + x with x, y, z in {0, 1}.
    faces = np.array(
        [
            [0, 2, 3], [0, 3, 1],  # -z
            [4, 5, 7], [4, 7, 6],  # +z
            [0, 1, 5], [0, 5, 4],  # -y
            [2, 6, 7], [2, 7, 3],  # +y
            [0, 4, 6], [0, 6, 2],  # -x
            [1, 3, 7], [1, 7, 5],  # +x
        ],
        dtype=np.int64,
    )  # fmt: skip
    return verts, faces


# --------------------------------------------------------------------------------------
# Polygon triangulation (ear clipping, holes bridged into the outline)
# --------------------------------------------------------------------------------------


def polygon_area(points_xy) -> float:
    """Signed area of a closed polygon (positive when counter-clockwise), square metres."""
    pts = np.asarray(points_xy, dtype=np.float64)
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _clean_loop(loop, eps: float) -> np.ndarray:
    """Drop repeated points (also a closing copy of the first) and collinear points."""
    pts = np.asarray(loop, dtype=np.float64).reshape(-1, 2)
    if not np.all(np.isfinite(pts)):
        raise ValueError("extrude_polygon: non-finite coordinate")
    out = [pts[k] for k in range(len(pts)) if k == 0 or np.abs(pts[k] - pts[k - 1]).max() > eps]
    while len(out) > 1 and np.abs(out[0] - out[-1]).max() <= eps:
        out.pop()
    # Remove, one at a time, points within eps of the line through their neighbours
    # (collinear points and zero-width spikes); the walls and caps stay consistent.
    k = 0
    while len(out) >= 3 and k < len(out):
        n = len(out)
        a, b, c = out[k - 1], out[k], out[(k + 1) % n]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if abs(cross) <= eps * max(float(np.hypot(*(c - a))), eps) or np.abs(c - a).max() <= eps:
            out.pop(k)
            k = max(k - 1, 0)
            continue
        k += 1
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def _cross2(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _points_in_triangle(pts: np.ndarray, a, b, c, eps: float) -> np.ndarray:
    """Boolean mask of points inside or on the boundary of the CCW triangle (a, b, c)."""
    d1 = (b[0] - a[0]) * (pts[:, 1] - a[1]) - (b[1] - a[1]) * (pts[:, 0] - a[0])
    d2 = (c[0] - b[0]) * (pts[:, 1] - b[1]) - (c[1] - b[1]) * (pts[:, 0] - b[0])
    d3 = (a[0] - c[0]) * (pts[:, 1] - c[1]) - (a[1] - c[1]) * (pts[:, 0] - c[0])
    return (d1 >= -eps) & (d2 >= -eps) & (d3 >= -eps)


def _in_sector(prev, apex, nxt, target) -> bool:
    """Is the direction apex->target inside the polygon's interior angle at ``apex``?

    The ring is counter-clockwise, so the interior lies to the left of prev->apex->nxt.
    """
    if _cross2(prev, apex, nxt) >= 0:  # convex corner: left of both edges
        return _cross2(prev, apex, target) >= 0 and _cross2(apex, nxt, target) >= 0
    # Reflex corner: anything not strictly inside the exterior wedge.
    return not (_cross2(prev, apex, target) < 0 and _cross2(apex, nxt, target) < 0)


def _segments_cross(p1, p2, q1, q2, eps: float) -> bool:
    """Do segments p1p2 and q1q2 properly intersect (sharing no endpoint)?"""
    d1 = _cross2(q1, q2, p1)
    d2 = _cross2(q1, q2, p2)
    d3 = _cross2(p1, p2, q1)
    d4 = _cross2(p1, p2, q2)
    return ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and (
        (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)
    )


def _bridge(ring: list[int], hole: list[int], pts: np.ndarray, eps: float) -> list[int]:
    """Splice ``hole`` (clockwise index loop) into ``ring`` (counter-clockwise) via a bridge.

    The bridge joins the hole's rightmost vertex M to a ring vertex visible from it: the
    classic ray cast to +x, refined by the reflex vertices inside the triangle (M, hit,
    candidate), with a final check that the bridge crosses no edge.
    """
    hxy = pts[hole]
    m_pos = int(np.lexsort((hxy[:, 1], hxy[:, 0]))[-1])  # max x, then max y
    m = hole[m_pos]
    mx, my = pts[m]
    n = len(ring)
    best_x, best_k = math.inf, None
    for k in range(n):
        a, b = pts[ring[k]], pts[ring[(k + 1) % n]]
        if (a[1] > my) == (b[1] > my) and not (abs(a[1] - my) <= eps or abs(b[1] - my) <= eps):
            continue
        if abs(b[1] - a[1]) <= eps:
            # Horizontal edge on the ray's line: hit its nearer endpoint.
            xs = [(a[0], k), (b[0], (k + 1) % n)]
            for x, kk in xs:
                if x >= mx - eps and abs(pts[ring[kk]][1] - my) <= eps and x < best_x:
                    best_x, best_k = x, kk
            continue
        t = (my - a[1]) / (b[1] - a[1])
        if t < -eps or t > 1 + eps:
            continue
        x = a[0] + t * (b[0] - a[0])
        if x >= mx - eps and x < best_x:
            best_x = x
            # Candidate: the endpoint with the larger x (or the one on the ray).
            if abs(a[1] - my) <= eps:
                best_k = k
            elif abs(b[1] - my) <= eps:
                best_k = (k + 1) % n
            else:
                best_k = k if a[0] > b[0] else (k + 1) % n
    candidates: list[int] = []
    if best_k is not None:
        c_pos = pts[ring[best_k]]
        hit = np.array([best_x, my])
        candidates.append(best_k)
        # Reflex ring vertices inside the triangle (M, hit, candidate) may block the view.
        tri = [np.array([mx, my]), hit, c_pos]
        if _cross2(*tri) < 0:
            tri = [tri[0], tri[2], tri[1]]
        blockers = []
        for k in range(n):
            if k == best_k:
                continue
            q = pts[ring[k]]
            prev, nxt = pts[ring[k - 1]], pts[ring[(k + 1) % n]]
            if _cross2(prev, q, nxt) >= 0:  # not reflex
                continue
            if _points_in_triangle(q[None, :], *tri, eps)[0]:
                ang = math.atan2(abs(q[1] - my), q[0] - mx)
                blockers.append((ang, float(np.hypot(q[0] - mx, q[1] - my)), k))
        blockers.sort()
        candidates = [k for _, _, k in blockers] + candidates
    # Fall back to every ring vertex by distance (robust against degenerate inputs).
    order = np.argsort(np.hypot(pts[ring][:, 0] - mx, pts[ring][:, 1] - my))
    candidates += [int(k) for k in order]
    edges = [(ring[k], ring[(k + 1) % n]) for k in range(n)]
    edges += [(hole[k], hole[(k + 1) % len(hole)]) for k in range(len(hole))]
    chosen = None
    for k in candidates:
        c = ring[k]
        cp = pts[c]
        if not _in_sector(pts[ring[k - 1]], cp, pts[ring[(k + 1) % n]], pts[m]):
            continue
        if any(
            _segments_cross(pts[m], cp, pts[u], pts[v], eps)
            for u, v in edges
            if u not in (m, c) and v not in (m, c)
        ):
            continue
        chosen = k
        break
    if chosen is None:
        raise ValueError("extrude_polygon: could not bridge a hole (does it overlap the outline?)")
    hole_seq = hole[m_pos:] + hole[:m_pos] + [m]
    return ring[: chosen + 1] + hole_seq + ring[chosen:]


def _ear_clip(ring: list[int], pts: np.ndarray, eps: float) -> list[tuple[int, int, int]]:
    """Triangulate a counter-clockwise (weakly simple) index ring by ear clipping."""
    ring = list(ring)
    tris: list[tuple[int, int, int]] = []
    area_eps = eps * eps
    while len(ring) > 3:
        n = len(ring)
        coords = pts[ring]
        found = None
        for k in range(n):
            ia, ib, ic = ring[k - 1], ring[k], ring[(k + 1) % n]
            a, b, c = pts[ia], pts[ib], pts[ic]
            if _cross2(a, b, c) <= area_eps:
                continue  # reflex or flat corner: not an ear
            inside = _points_in_triangle(coords, a, b, c, eps)
            if inside.any():
                # Ignore the ear's own corners and points at the same place (bridge copies).
                same = (
                    (np.abs(coords - a).max(axis=1) <= eps)
                    | (np.abs(coords - b).max(axis=1) <= eps)
                    | (np.abs(coords - c).max(axis=1) <= eps)
                )
                if (inside & ~same).any():
                    continue
            found = k
            break
        if found is None:
            # Numerically degenerate remainder: clip the most convex corner so we terminate.
            crosses = [_cross2(pts[ring[k - 1]], pts[ring[k]], pts[ring[(k + 1) % n]]) for k in range(n)]
            found = int(np.argmax(crosses))
        k = found
        tris.append((ring[k - 1], ring[k], ring[(k + 1) % n]))
        ring.pop(k)
    if len(ring) == 3:
        tris.append((ring[0], ring[1], ring[2]))
    return tris


def triangulate_polygon(outline_xy, holes: Sequence = (), eps: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a simple polygon with holes.

    ``outline_xy`` is an (N, 2) loop (either orientation; a closing copy of the first point
    is allowed); each hole is an (K, 2) loop strictly inside the outline, not touching
    another hole. Repeated and collinear points are removed. Returns ``(points, triangles)``:
    the cleaned points (outline first, then each hole, outline counter-clockwise and holes
    clockwise) and (M, 3) triangles winding counter-clockwise (normal +z).
    """
    points, loops = _prepare_loops(outline_xy, holes, eps)
    tris = _triangulate_loops(points, loops, eps)
    return points, tris


def _prepare_loops(outline_xy, holes, eps: float) -> tuple[np.ndarray, list[list[int]]]:
    loops_xy = []
    outer = _clean_loop(outline_xy, eps)
    if len(outer) < 3 or abs(polygon_area(outer)) <= eps * eps:
        raise ValueError("extrude_polygon: the outline needs at least 3 non-collinear points")
    if polygon_area(outer) < 0:
        outer = outer[::-1]
    loops_xy.append(outer)
    for h in holes:
        hole = _clean_loop(h, eps)
        if len(hole) < 3 or abs(polygon_area(hole)) <= eps * eps:
            raise ValueError("extrude_polygon: every hole needs at least 3 non-collinear points")
        if polygon_area(hole) > 0:
            hole = hole[::-1]
        loops_xy.append(hole)
    points = np.concatenate(loops_xy)
    loops, start = [], 0
    for lp in loops_xy:
        loops.append(list(range(start, start + len(lp))))
        start += len(lp)
    return points, loops


def _triangulate_loops(points: np.ndarray, loops: list[list[int]], eps: float) -> np.ndarray:
    ring = loops[0]
    holes = sorted(loops[1:], key=lambda h: -float(points[h][:, 0].max()))
    for hole in holes:
        ring = _bridge(ring, hole, points, eps)
    tris = _ear_clip(ring, points, eps)
    return np.array(tris, dtype=np.int64).reshape(-1, 3)


def extrude_polygon(outline_xy, height: float, holes: Sequence = (), eps: float = 1e-9) -> Mesh:
    """A closed prism over a polygon with holes: the polygon extruded from z=0 to z=height.

    ``outline_xy``: (N, 2) loop in metres, either orientation, must be simple (no
    self-intersection); ``holes``: loops strictly inside it, pairwise disjoint. Repeated
    and collinear points are dropped. The result is watertight with outward normals: the
    bottom cap faces -z, the top cap +z, the walls face away from the material (into a
    hole for hole walls). Vertices are shared between caps and walls.
    """
    if not height > 0:
        raise ValueError(f"extrude_polygon: height must be > 0, got {height}")
    points, loops = _prepare_loops(outline_xy, holes, eps)
    tris = _triangulate_loops(points, loops, eps)
    n = len(points)
    verts = np.concatenate(
        [np.column_stack([points, np.zeros(n)]), np.column_stack([points, np.full(n, float(height))])]
    )
    faces = [tris[:, [0, 2, 1]], tris + n]
    for loop in loops:
        i = np.asarray(loop)
        j = np.roll(i, -1)
        faces.append(np.stack([i, j, j + n], axis=1))
        faces.append(np.stack([i, j + n, i + n], axis=1))
    return verts, np.concatenate(faces).astype(np.int64)


# --------------------------------------------------------------------------------------
# Mesh utilities
# --------------------------------------------------------------------------------------


def transform(mesh: Mesh, matrix: np.ndarray) -> Mesh:
    """Apply a 4x4 rigid (or any affine, orientation-preserving) transform to a mesh."""
    verts, faces = mesh
    m = np.asarray(matrix, dtype=np.float64)
    out = verts @ m[:3, :3].T + m[:3, 3]
    if np.linalg.det(m[:3, :3]) < 0:  # a mirror would turn the faces inside out
        faces = faces[:, [0, 2, 1]]
    return out, faces


def merge(*meshes: Mesh) -> Mesh:
    """Concatenate meshes into one (no vertex welding)."""
    verts, faces, off = [], [], 0
    for v, f in meshes:
        verts.append(np.asarray(v, dtype=np.float64))
        faces.append(np.asarray(f, dtype=np.int64) + off)
        off += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def face_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Right-hand (outward) face normals, unit length; zero for degenerate faces."""
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def signed_volume(verts: np.ndarray, faces: np.ndarray) -> float:
    """Volume (m^3) enclosed by a closed mesh; positive when the normals point outward."""
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def is_watertight(faces: np.ndarray) -> bool:
    """Every directed edge appears exactly once and its reverse exactly once."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    if (counts != 1).any():
        return False
    fwd = {tuple(x) for x in uniq.tolist()}
    return all((b, a) in fwd for a, b in fwd)


def _corner_normals(verts: np.ndarray, faces: np.ndarray, smooth_angle_deg: float) -> np.ndarray:
    """Per-corner normals (M, 3, 3): at each corner, the area-weighted mean of the normals of
    the faces around that vertex that lie within ``smooth_angle_deg`` of the corner's face."""
    fn = face_normals(verts, faces)
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    weighted = 0.5 * np.cross(b - a, c - a)  # area-weighted normals
    n_corner = faces.size
    corner_vertex = faces.reshape(-1)
    corner_face = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(corner_vertex, kind="stable")
    sorted_vertex = corner_vertex[order]
    starts = np.flatnonzero(np.r_[True, sorted_vertex[1:] != sorted_vertex[:-1]])
    lengths = np.diff(np.r_[starts, n_corner])
    group = np.repeat(np.arange(len(starts)), lengths)  # group of each sorted corner
    per = lengths[group]  # group size seen from each sorted corner
    # All ordered pairs (i, j) of sorted corners that share a vertex.
    i_sorted = np.repeat(np.arange(n_corner), per)
    first = np.repeat(np.cumsum(per) - per, per)
    j_sorted = starts[group[i_sorted]] + (np.arange(i_sorted.size) - first)
    fi, fj = corner_face[order[i_sorted]], corner_face[order[j_sorted]]
    keep = np.einsum("ij,ij->i", fn[fi], fn[fj]) >= np.cos(np.radians(smooth_angle_deg))
    acc = np.zeros((n_corner, 3))
    np.add.at(acc, order[i_sorted[keep]], weighted[fj[keep]])
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    flat = fn[corner_face]
    out = np.where(norm > 0, acc / np.where(norm > 0, norm, 1.0), flat)
    return out.reshape(-1, 3, 3)


def write_obj(path, verts, faces, smooth_angle_deg: float = 30.0, name: str | None = None) -> Path:
    """Write a triangle mesh as a Wavefront OBJ with per-corner normals (``f v//vn``).

    Normals follow the face winding (outward for meshes made here); faces meeting at less
    than ``smooth_angle_deg`` share an averaged normal (smooth cylinder sides, sharp cap
    edges). Coordinates are written in metres as given. The file is written to a temporary
    name and renamed, so a reader never sees a half-written file. Returns the path.
    """
    path = Path(path)
    verts = np.asarray(verts, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if verts.ndim != 2 or verts.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError("write_obj: verts must be (N, 3) and faces (M, 3)")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(verts)):
        raise ValueError("write_obj: a face index is out of range")
    corner = _corner_normals(verts, faces, smooth_angle_deg).reshape(-1, 3)
    rounded = np.round(corner, 6) + 0.0  # + 0.0 turns -0.0 into 0.0
    normals, inverse = np.unique(rounded, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1, 3)
    lines = ["# generated by lerobot_transporter.envs.assets.meshes"]
    lines.append(f"o {name or path.stem}")
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts.tolist()]
    lines += [f"vn {x:.6g} {y:.6g} {z:.6g}" for x, y, z in normals.tolist()]
    lines += [
        f"f {a + 1}//{na + 1} {b + 1}//{nb + 1} {c + 1}//{nc + 1}"
        for (a, b, c), (na, nb, nc) in zip(faces.tolist(), inverse.tolist())
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path
