"""Eval videos (``render_view``): the default top-down render unchanged and free, the front camera
captured during a primitive (the arm moves between captures), nothing captured unless rendered,
and lerobot-eval writing every frame of the episode, the final action included."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import lerobot_transporter.envs  # noqa: F401  (registers ravens/<task>)
from lerobot_transporter.envs import gym_id
from lerobot_transporter.envs.gym_env import RENDER_FPS
from lerobot_transporter.envs.video import VIDEO_FPS, EpisodeVideo, check_render_args

FRONT_SHAPE = (480, 640, 3)


def _env(**kwargs):
    return gym.make(gym_id("block-insertion"), heightmap_source="orthographic", **kwargs)


def _count_renders(monkeypatch) -> list:
    calls = []
    render = EpisodeVideo._render

    def counting(self, world):
        calls.append(world.steps)
        return render(self, world)

    monkeypatch.setattr(EpisodeVideo, "_render", counting)
    return calls


def test_default_view_render_is_the_colour_map_and_installs_nothing():
    env = _env()
    try:
        u = env.unwrapped
        assert u.render_view == "topdown" and u.video is None
        assert env.metadata["render_fps"] == RENDER_FPS and "render_view" not in env.metadata
        obs, _ = env.reset(seed=0)
        assert np.array_equal(env.render(), obs["pixels"]["color"])
        obs, *_ = env.step(u.oracle_action())
        assert u.world.on_step is None
        frame = env.render()
        assert frame.shape == (320, 160, 3) and np.array_equal(frame, obs["pixels"]["color"])
        assert u.pop_render_videos() == []
    finally:
        env.close()


def test_front_view_captures_the_arm_moving_during_the_step(monkeypatch):
    renders = _count_renders(monkeypatch)
    env = _env(render_view="front")
    try:
        u = env.unwrapped
        assert env.metadata["render_fps"] == VIDEO_FPS == 24 and u.video.every == 480 // 24
        u.video.keep_step_frames = True
        env.reset(seed=0)
        first = env.render()
        assert first.shape == FRONT_SHAPE and first.dtype == np.uint8
        steps0 = u.world.steps
        _, reward, terminated, _, _ = env.step(u.oracle_action())
        assert reward == pytest.approx(1.0) and terminated
        frames = u.video.step_frames
        sim_steps = u.world.steps - steps0
        # one frame every 20 simulation steps of the primitive and settling, plus the end state
        assert len(frames) == u.video.step_captures == sim_steps // 20 + 1 and len(frames) > 30
        assert all(f.shape == FRONT_SHAPE and f.dtype == np.uint8 for f in frames)
        moved = [np.abs(a.astype(np.int16) - b).mean() > 0.1 for a, b in zip(frames, frames[1:])]
        assert np.mean(moved) > 0.8, "the arm should move between most captures"
        assert np.abs(frames[len(frames) // 2].astype(np.int16) - first).mean() > 2
        assert np.array_equal(env.render(), frames[-1])  # the end state, not rendered again
        assert len(renders) == 1 + len(frames)

        (clip,) = u.pop_render_videos()
        assert clip.n_frames == 1 + len(frames) and clip.fps == 24
    finally:
        env.close()


def test_front_view_video_decodes_to_its_frames(tmp_path):
    av = pytest.importorskip("av")
    env = _env(render_view="front")
    try:
        u = env.unwrapped
        env.reset(seed=0)
        env.render()
        env.step(u.oracle_action())
        assert u.video.step_frames == []  # kept only when asked (keep_step_frames)
        n = 1 + u.video.step_captures
        path = u.pop_render_videos()[0].save(tmp_path / "episode.mp4")
    finally:
        env.close()
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        assert float(stream.average_rate) == 24
    assert len(decoded) == n and decoded[0].shape == FRONT_SHAPE


def test_front_view_without_render_captures_nothing(monkeypatch):
    renders = _count_renders(monkeypatch)
    env = _env(render_view="front")
    try:
        u = env.unwrapped
        env.reset(seed=0)
        _, reward, *_ = env.step(u.oracle_action())  # nobody asked for a frame
        assert reward == pytest.approx(1.0)
        assert renders == [] and u.video.step_captures == 0 and u.world.on_step is None
        assert u.pop_render_videos() == []
        u.limit_render_videos(0)  # a video budget of 0: render() shows the view but records nothing
        env.reset(seed=1)
        assert env.render().shape == FRONT_SHAPE
        env.step(u.oracle_action())
        assert len(renders) == 1 and u.pop_render_videos() == []
    finally:
        env.close()


def test_render_arguments_are_checked():
    check_render_args("topdown", 7)  # the fps only matters for a camera view
    with pytest.raises(ValueError, match="render_view"):
        check_render_args("side", 24)
    with pytest.raises(ValueError, match="render_fps"):
        check_render_args("front", 7)
    from lerobot_transporter.envs.world import SIM_HZ

    check_render_args("front", SIM_HZ // 20, hz=SIM_HZ)


# ---------------------------------------------------------------- through LeRobot
def _eval_script():
    path = Path(__file__).resolve().parents[1] / "scripts" / "make_eval_video_frames.py"
    spec = importlib.util.spec_from_file_location("make_eval_video_frames", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def lerobot_eval(monkeypatch):
    """lerobot_eval with its rollout / write_video restored after the test (the hooks are global)."""
    pytest.importorskip("lerobot")
    from lerobot.scripts import lerobot_eval

    monkeypatch.setattr(lerobot_eval, "rollout", lerobot_eval.rollout)
    monkeypatch.setattr(lerobot_eval, "write_video", lerobot_eval.write_video)
    return lerobot_eval


def test_lerobot_config_passes_render_view_and_checks_it():
    pytest.importorskip("lerobot")
    from lerobot.envs.factory import make_env_config
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()

    cfg = make_env_config("ravens", task="block-insertion", render_view="front")
    assert cfg.gym_kwargs["render_view"] == "front" and cfg.gym_kwargs["render_fps"] == 24
    assert make_env_config("ravens", task="block-insertion").render_view == "topdown"
    with pytest.raises(ValueError, match="render_view"):
        make_env_config("ravens", task="block-insertion", render_view="side")


def test_lerobot_eval_default_view_writes_one_colour_map_per_step_without_hooks(lerobot_eval, tmp_path):
    script = _eval_script()
    info = script.run_oracle_eval("block-insertion", 0, tmp_path, view="topdown")
    assert not getattr(lerobot_eval.rollout, "__ravens_video_hook__", False)
    frames, fps = script.read_video(Path(info["video_paths"][0]))
    # LeRobot keeps frames[: done_index + 1]: the reset frame only, for a one-step success
    assert fps == RENDER_FPS and len(frames) == 1 and frames[0].shape == (320, 160, 3)


def test_lerobot_eval_front_view_writes_the_whole_episode(lerobot_eval, tmp_path):
    script = _eval_script()
    info = script.run_oracle_eval("block-insertion", 0, tmp_path, view="front")
    assert getattr(lerobot_eval.rollout, "__ravens_video_hook__", False)
    assert info["per_episode"][0]["success"]
    frames, fps = script.read_video(Path(info["video_paths"][0]))
    assert fps == 24 and frames[0].shape == FRONT_SHAPE
    # the reset frame and the frames of the (final, successful) pick-and-place: ~1.8 s at 24 fps
    assert len(frames) > 30
    assert np.abs(frames[-1].astype(np.int16) - frames[0]).mean() > 1  # the block has moved


def test_lerobot_eval_front_view_with_async_envs_writes_one_video_per_sub_env(lerobot_eval, tmp_path):
    """The default for --eval.batch_size > 1: the sub-envs run in other processes."""
    script = _eval_script()
    info = script.run_oracle_eval("block-insertion", 0, tmp_path, view="front", n_episodes=2, n_envs=2,
                                  use_async_envs=True)
    assert len(info["video_paths"]) == 2
    firsts = []
    for path in info["video_paths"]:
        frames, fps = script.read_video(Path(path))
        assert fps == 24 and frames[0].shape == FRONT_SHAPE and len(frames) > 30
        firsts.append(frames[0])
    assert np.abs(firsts[0].astype(np.int16) - firsts[1]).mean() > 0.1  # two seeds, two scenes


def test_write_video_hook_passes_other_frames_through(lerobot_eval, tmp_path):
    av = pytest.importorskip("av")
    from lerobot_transporter.envs.video import install_lerobot_eval_hooks

    assert install_lerobot_eval_hooks() and install_lerobot_eval_hooks()  # idempotent
    path = tmp_path / "plain.mp4"
    lerobot_eval.write_video(str(path), np.zeros((3, 32, 48, 3), np.uint8), 2)
    with av.open(str(path)) as container:
        assert len(list(container.decode(video=0))) == 3
