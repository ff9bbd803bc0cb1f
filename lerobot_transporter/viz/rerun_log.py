"""``QMapLogger``: one Transporter decision step at a time into a rerun recording.

Timelines: ``step`` (decision index over the whole recording), ``episode`` and
``episode_step`` (index inside the episode). Entity paths (``root`` prefix, default none):

===============================  ===================  =============================================
path                             type                 content
===============================  ===================  =============================================
``obs/color``                    Image (H, W, 3)      fused top-down colour map (uint8)
``obs/height``                   DepthImage (H, W)    height map, mm (meter=1000, turbo colormap)
``obs/cameras/<cam>/color``      Image (480, 640, 3)  raw camera colour, when present
``obs/cameras/<cam>/depth``      DepthImage           raw camera depth, mm, when present
``pick/color``                   Image (H, W, 3)      colour map (background of the pick view)
``pick/heatmap``                 Image (H, W, 3)      pick Q-map, jet, opacity 0.6 (policy only)
``pick/argmax``                  Points2D (1)         the policy's pick pixel (x = col, y = row)
``pick/action``                  Points2D (1)         pick of the executed / recorded action
``place/color``                  Image (H, W, 3)      colour map (background of the place view)
``place/heatmap``                Image (H, W, 3)      place Q-map maxed over rotations, jet
``place/argmax``                 Points2D (1)         the policy's place pixel
``place/argmax_yaw``             Arrows2D (1)         the policy's object rotation at that pixel
``place/action``                 Points2D (2)         pick and place of the executed action
``place/action_yaw``             Arrows2D (1)         object rotation of the executed action
``qmaps/pick``                   Tensor (H, W)        pick probabilities (softmax over pixels)
``qmaps/place_max``              Tensor (H, W)        place probabilities, max over rotations
``qmaps/place``                  Tensor (n, H, W)     full place volume (only ``log_volume=True``)
``qmaps/rotation_scores``        BarChart (n)         place probability per rotation bin at the
                                                      chosen place pixel
``action``                       Scalars (14)         the executed action (schema.ACTION_NAMES)
``metrics/reward``               Scalars (1)          reward of the step taken from this frame
``metrics/success``              Scalars (1)          ``is_success`` after that step (0 / 1)
``log``                          TextLog              episode starts, seeds, outcomes
===============================  ===================  =============================================

Arrows: the object's +x axis after the place rotation (place yaw - pick yaw), drawn from the
place pixel; image x = col (world +x), image y = row (world +y).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from .. import schema
from .qmaps import QMaps, action_to_pixels, colorize, yaw_vector

APP_ID = "lerobot_transporter"
MODES = ("auto", "save", "spawn", "serve")
ARROW_LENGTH_PX = 20.0
HEATMAP_OPACITY = 0.6

ENTITY_PATHS = (
    "obs/color", "obs/height", "pick/color", "pick/heatmap", "pick/argmax", "pick/action",
    "place/color", "place/heatmap", "place/argmax", "place/argmax_yaw", "place/action",
    "place/action_yaw", "qmaps/pick", "qmaps/place_max", "qmaps/rotation_scores", "action",
    "metrics/reward", "metrics/success", "log",
)  # fmt: skip


def has_display() -> bool:
    """True where a viewer window can open (macOS / Windows, or X11 / Wayland set)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def resolve_mode(mode: str) -> str:
    """``auto`` -> ``spawn`` with a display, else ``save``."""
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
    if mode == "auto":
        return "spawn" if has_display() else "save"
    return mode


def default_blueprint():
    """Views: colour + height, pick, place, rotation scores, action / reward plots."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial2DView(origin="obs/color", name="colour"),
                         rrb.Spatial2DView(origin="obs/height", name="height (mm)")),
            rrb.Spatial2DView(origin="pick", name="pick Q-map"),
            rrb.Spatial2DView(origin="place", name="place Q-map (max over rotations)"),
            rrb.Vertical(rrb.BarChartView(origin="qmaps/rotation_scores", name="place score per rotation"),
                         rrb.TimeSeriesView(origin="metrics", name="reward / success"),
                         rrb.TimeSeriesView(origin="action", name="action"),
                         rrb.TextLogView(origin="log", name="log")),
        ),
        collapse_panels=True,
    )


class QMapLogger:
    """Logs decision steps to a rerun ``RecordingStream`` of its own (not the global one).

    Use ``QMapLogger.open(mode, path)`` (``save`` -> ``.rrd`` file, ``spawn`` -> a viewer,
    ``serve`` -> gRPC server + web viewer), then ``begin_episode``, ``log_step`` per decision
    (and ``log_outcome`` after the env step), and ``close``.
    """

    def __init__(self, recording, log_volume: bool = False):
        self.rec = recording
        self.log_volume = bool(log_volume)
        self.step = 0
        self.episode = -1
        self.episode_step = 0
        self.path: Path | None = None
        self._static_done = False

    # ------------------------------------------------------------------ construction
    @classmethod
    def open(cls, mode: str = "auto", path: str | Path | None = None, *, application_id: str = APP_ID,
             recording_id: str | None = None, log_volume: bool = False, grpc_port: int | None = None,
             web_port: int | None = None, open_browser: bool = False, blueprint: bool = True) -> QMapLogger:
        import rerun as rr

        mode = resolve_mode(mode)
        rec = rr.RecordingStream(application_id, recording_id=recording_id)
        bp = default_blueprint() if blueprint else None
        logger = cls(rec, log_volume=log_volume)
        if mode == "save":
            if path is None:
                raise ValueError("mode 'save' needs a path for the .rrd file")
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            rec.save(path, default_blueprint=bp)
            logger.path = path
        elif mode == "spawn":
            rec.spawn(default_blueprint=bp)
        else:  # serve
            uri = rec.serve_grpc(grpc_port=grpc_port, default_blueprint=bp)
            rr.serve_web_viewer(web_port=web_port, open_browser=open_browser, connect_to=uri)
            logger.uri = uri
        return logger

    def close(self) -> None:
        if self.rec is not None:
            self.rec.flush()
            if self.path is not None:
                self.rec.disconnect()
            self.rec = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ helpers
    def _set_time(self) -> None:
        self.rec.set_time("step", sequence=self.step)
        self.rec.set_time("episode", sequence=max(self.episode, 0))
        self.rec.set_time("episode_step", sequence=self.episode_step)

    def _log_static(self) -> None:
        import rerun as rr

        if self._static_done:
            return
        self.rec.log("action", rr.SeriesLines(names=list(schema.ACTION_NAMES)), static=True)
        self.rec.log("metrics/reward", rr.SeriesLines(names=["reward"]), static=True)
        self.rec.log("metrics/success", rr.SeriesPoints(names=["success"]), static=True)
        self._static_done = True

    def text(self, message: str) -> None:
        import rerun as rr

        self._set_time()
        self.rec.log("log", rr.TextLog(message))

    # ------------------------------------------------------------------ public API
    def begin_episode(self, description: str = "") -> None:
        """Start a new episode: the ``episode`` timeline advances, ``episode_step`` restarts."""
        self.episode += 1
        self.episode_step = 0
        self._log_static()
        self.text(f"episode {self.episode} {description}".strip())

    def log_step(self, color, height_mm, action=None, qmaps: QMaps | None = None,
                 cameras: dict | None = None, depths: dict | None = None,
                 reward: float | None = None, success: bool | None = None) -> None:
        """Log one decision step (the observation and what was decided from it).

        color: (H, W, 3) uint8 or (3, H, W) float [0, 1]; height_mm: (H, W) or (1, H, W);
        action: (14,) executed / recorded action, or None (a final observation);
        qmaps: the policy's maps for this observation, or None (no policy);
        cameras / depths: raw camera colour (480, 640, 3) / depth (480, 640) mm by name;
        reward / success: the outcome of the step, when known already (datasets).
        The step counters advance after the call.
        """
        import rerun as rr

        if self.episode < 0:
            self.begin_episode()
        self._set_time()
        col = to_hwc_uint8(color)
        height = np.asarray(height_mm, dtype=np.float32).reshape(col.shape[:2])
        log = self.rec.log
        log("obs/color", rr.Image(col))
        log("obs/height", rr.DepthImage(height, meter=schema.HEIGHT_SCALE_MM, colormap="turbo"))
        for cam, img in (cameras or {}).items():
            log(f"obs/cameras/{cam}/color", rr.Image(to_hwc_uint8(img)))
        for cam, dep in (depths or {}).items():
            log(f"obs/cameras/{cam}/depth", rr.DepthImage(np.asarray(dep, np.float32).squeeze(),
                                                         meter=schema.HEIGHT_SCALE_MM))
        log("pick/color", rr.Image(col, draw_order=0.0))
        log("place/color", rr.Image(col, draw_order=0.0))
        if qmaps is not None:
            self._log_qmaps(qmaps)
        else:
            for p in ("pick/heatmap", "pick/argmax", "place/heatmap", "place/argmax", "place/argmax_yaw"):
                log(p, rr.Clear(recursive=False))
        if action is not None:
            ap = action_to_pixels(action, shape=col.shape[:2])
            pick_xy = [ap.pick_pixel[1], ap.pick_pixel[0]]
            place_xy = [ap.place_pixel[1], ap.place_pixel[0]]
            log("pick/action", rr.Points2D([pick_xy], radii=4.0, colors=[[255, 255, 255]], labels=["action pick"],
                                           draw_order=3.0))
            log("place/action", rr.Points2D([pick_xy, place_xy], radii=4.0, colors=[[255, 255, 255], [255, 255, 255]],
                                            labels=["action pick", "action place"], draw_order=3.0))
            log("place/action_yaw", rr.Arrows2D(origins=[place_xy], vectors=[yaw_vector(ap.yaw, ARROW_LENGTH_PX)],
                                                colors=[[255, 255, 255]], radii=1.5, draw_order=3.0))
            log("action", rr.Scalars(np.asarray(action, dtype=np.float64).reshape(-1)))
        else:
            for p in ("pick/action", "place/action", "place/action_yaw"):
                log(p, rr.Clear(recursive=False))
        if reward is not None or success is not None:
            self._log_outcome(reward, success)
        self.step += 1
        self.episode_step += 1

    def log_outcome(self, reward: float | None, success: bool | None) -> None:
        """The outcome of the step taken from the last logged frame (logged at that frame)."""
        self.step -= 1
        self.episode_step -= 1
        self._set_time()
        self._log_outcome(reward, success)
        self.step += 1
        self.episode_step += 1

    def _log_outcome(self, reward, success) -> None:
        import rerun as rr

        if reward is not None:
            self.rec.log("metrics/reward", rr.Scalars([float(reward)]))
        if success is not None:
            self.rec.log("metrics/success", rr.Scalars([float(bool(success))]))

    def _log_qmaps(self, q: QMaps) -> None:
        import rerun as rr

        log = self.rec.log
        pick_xy = [q.pick_pixel[1], q.pick_pixel[0]]
        place_xy = [q.place_pixel[1], q.place_pixel[0]]
        log("pick/heatmap", rr.Image(colorize(q.pick), opacity=HEATMAP_OPACITY, draw_order=1.0))
        log("pick/argmax", rr.Points2D([pick_xy], radii=3.0, colors=[[255, 0, 0]], labels=["pick"], draw_order=2.0))
        log("place/heatmap", rr.Image(colorize(q.place_max), opacity=HEATMAP_OPACITY, draw_order=1.0))
        log("place/argmax", rr.Points2D([place_xy], radii=3.0, colors=[[255, 0, 0]],
                                        labels=[f"place, bin {q.place_bin} ({np.degrees(q.place_yaw):.0f} deg)"],
                                        draw_order=2.0))
        log("place/argmax_yaw", rr.Arrows2D(origins=[place_xy], vectors=[yaw_vector(q.place_yaw, ARROW_LENGTH_PX)],
                                            colors=[[255, 0, 0]], radii=1.5, draw_order=2.0))
        log("qmaps/pick", rr.Tensor(q.pick, dim_names=["row", "col"]))
        log("qmaps/place_max", rr.Tensor(q.place_max, dim_names=["row", "col"]))
        if self.log_volume:
            log("qmaps/place", rr.Tensor(q.place, dim_names=["rotation", "row", "col"]))
        log("qmaps/rotation_scores", rr.BarChart(q.rotation_scores.astype(np.float64)))


def to_hwc_uint8(img) -> np.ndarray:
    """(H, W, 3) uint8 or (3, H, W) / (H, W, 3) float in [0, 1] (tensor or array) -> (H, W, 3) uint8."""
    a = img.detach().cpu().numpy() if hasattr(img, "detach") else np.asarray(img)
    if a.ndim == 3 and a.shape[0] == 3 and a.shape[-1] != 3:
        a = np.transpose(a, (1, 2, 0))
    if a.dtype != np.uint8:
        a = np.clip(np.round(a.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(a)
