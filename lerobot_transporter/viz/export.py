"""Static PNG panels of the Transporter's Q-maps (like the paper's Q-map figure), with cv2.

``qmap_panel(color, height_mm, qmaps)`` -> one RGB image, left to right: the fused colour map,
the height map (turbo colour map, mm), the pick Q-map over the colour map with the chosen pick
(circle), the place Q-map maxed over rotations with the pick (circle), the chosen place
(cross) and the place rotation as an arrow, and a bar plot of the place probability per
rotation bin at the chosen pixel. Heat maps use jet, scaled to each map's own max.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .qmaps import QMaps, colorize, overlay, yaw_vector

SCALE = 2
TITLE_H = 28
BAR_W = 300


def _titled(img: np.ndarray, title: str, width: int | None = None) -> np.ndarray:
    import cv2

    w = width or img.shape[1]
    out = np.full((img.shape[0] + TITLE_H, w, 3), 255, np.uint8)
    out[TITLE_H:, :img.shape[1]] = img
    cv2.putText(out, title, (4, TITLE_H - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def _up(img: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.repeat(np.repeat(img, SCALE, axis=0), SCALE, axis=1))


def _mark(img: np.ndarray, pix, kind: str, color=(255, 255, 255)) -> None:
    import cv2

    c = (int(pix[1] * SCALE + SCALE // 2), int(pix[0] * SCALE + SCALE // 2))
    if kind == "circle":
        cv2.circle(img, c, 8, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.circle(img, c, 8, color, 2, cv2.LINE_AA)
    else:
        cv2.drawMarker(img, c, (0, 0, 0), cv2.MARKER_CROSS, 18, 4, cv2.LINE_AA)
        cv2.drawMarker(img, c, color, cv2.MARKER_CROSS, 18, 2, cv2.LINE_AA)


def _arrow(img: np.ndarray, pix, yaw: float, color=(255, 255, 255), length: float = 22.0) -> None:
    import cv2

    dx, dy = yaw_vector(yaw, length * SCALE)
    o = (int(pix[1] * SCALE + SCALE // 2), int(pix[0] * SCALE + SCALE // 2))
    e = (int(round(o[0] + dx)), int(round(o[1] + dy)))
    cv2.arrowedLine(img, o, e, (0, 0, 0), 5, cv2.LINE_AA, tipLength=0.3)
    cv2.arrowedLine(img, o, e, color, 2, cv2.LINE_AA, tipLength=0.3)


def _bars(scores: np.ndarray, chosen: int, height: int) -> np.ndarray:
    """Bar plot (height x BAR_W) of per-rotation probabilities; the chosen bin in red."""
    import cv2

    img = np.full((height, BAR_W, 3), 255, np.uint8)
    n = len(scores)
    left, right, top, bottom = 34, 8, 10, 40
    pw, ph = BAR_W - left - right, height - top - bottom
    top_val = float(np.max(scores)) if np.max(scores) > 0 else 1.0
    cv2.line(img, (left, top + ph), (left + pw, top + ph), (0, 0, 0), 1)
    cv2.line(img, (left, top), (left, top + ph), (0, 0, 0), 1)
    bw = pw / n
    for k, s in enumerate(scores):
        h = int(round(ph * float(s) / top_val))
        x0 = int(left + k * bw + 1)
        x1 = max(x0 + 1, int(left + (k + 1) * bw - 1))
        col = (220, 30, 30) if k == chosen else (60, 90, 200)
        cv2.rectangle(img, (x0, top + ph - h), (x1, top + ph), col, -1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k in range(0, n, max(1, n // 6)):
        deg = -k * 360.0 / n
        deg = (deg + 180.0) % 360.0 - 180.0
        cv2.putText(img, f"{deg:.0f}", (int(left + k * bw), top + ph + 14), font, 0.33, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "object rotation (deg)", (left, top + ph + 32), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"{top_val:.2g}", (2, top + 8), font, 0.32, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "0", (20, top + ph), font, 0.32, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def height_max_mm(height_mm: np.ndarray) -> float:
    """Top of the height panel's colour scale (mm; at least 1)."""
    return max(float(np.max(height_mm)), 1.0)


def _scene_panels(color: np.ndarray, height_mm: np.ndarray, titles: tuple[str, str]) -> tuple[np.ndarray, list]:
    """(colour as HWC uint8, [titled colour panel, titled height panel (colormap, mm)])."""
    from .rerun_log import to_hwc_uint8

    col = to_hwc_uint8(color)
    height = np.asarray(height_mm, dtype=np.float32).reshape(col.shape[:2])
    return col, [_titled(_up(col), titles[0]),
                 _titled(_up(colorize(height, 0.0, height_max_mm(height))), titles[1])]


def _join(panels: list, title: str = "") -> np.ndarray:
    """Panels side by side with 6 px white gaps, optionally under a title."""
    gap = np.full((panels[0].shape[0], 6, 3), 255, np.uint8)
    row = []
    for p in panels:
        row += [p, gap]
    body = np.concatenate(row[:-1], axis=1)
    return _titled(body, title) if title else body


def panel_numbers(height_mm: np.ndarray, q: QMaps) -> dict:
    """The numbers a Q-map row's panel titles show (``sidecar.qmap_panel_titles`` words them)."""
    return {"height_max_mm": height_max_mm(height_mm), "pick_q_max": float(q.pick.max()),
            "n_rotations": int(q.n_rotations), "place_bin": int(q.place_bin),
            "place_yaw_deg": float(math.degrees(q.place_yaw))}


def qmap_panel(color: np.ndarray, height_mm: np.ndarray, q: QMaps, title: str = "",
               titles: dict | None = None) -> np.ndarray:
    """One (rows, cols, 3) uint8 RGB figure for one observation and its Q-maps; ``titles``
    (default: ``sidecar.qmap_panel_titles(panel_numbers(height_mm, q))``) labels the panels."""
    from .sidecar import qmap_panel_titles

    titles = titles or qmap_panel_titles(panel_numbers(height_mm, q))
    col, panels = _scene_panels(color, height_mm, (titles["colour"], titles["height"]))
    pick = _up(overlay(col, q.pick))
    _mark(pick, q.pick_pixel, "circle")
    panels.append(_titled(pick, titles["pick"]))
    place = _up(overlay(col, q.place_max))
    _mark(place, q.pick_pixel, "circle", (200, 200, 200))
    _arrow(place, q.place_pixel, q.place_yaw)
    _mark(place, q.place_pixel, "cross")
    panels.append(_titled(place, titles["place"]))
    panels.append(_titled(_bars(q.rotation_scores, q.place_bin, col.shape[0] * SCALE), titles["rotation"], BAR_W))
    return _join(panels, title)


def result_panel(color: np.ndarray, height_mm: np.ndarray, title: str = "",
                 titles: tuple[str, str] | None = None) -> np.ndarray:
    """The scene after the last executed action: colour and height map side by side."""
    titles = titles or ("colour after", f"height after (0-{height_max_mm(height_mm):.0f} mm)")
    return _join(_scene_panels(color, height_mm, titles)[1], title)


def stack_rows(rows: list[np.ndarray]) -> np.ndarray:
    """Stack panels vertically (padded with white to the widest)."""
    w = max(r.shape[1] for r in rows)
    out = []
    for r in rows:
        pad = np.full((r.shape[0], w - r.shape[1], 3), 255, np.uint8)
        out.append(np.concatenate([r, pad], axis=1))
        out.append(np.full((8, w, 3), 255, np.uint8))
    return np.concatenate(out[:-1], axis=0)


def save_png(img: np.ndarray, path: str | Path) -> Path:
    """Write an RGB uint8 image as PNG (parent directories created)."""
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(img[..., ::-1])):
        raise OSError(f"could not write {path}")
    return path
