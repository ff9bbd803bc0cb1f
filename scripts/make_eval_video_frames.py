"""The eval video of one oracle episode through LeRobot's own eval loop, and a frame grab of it.

    .venv/bin/python scripts/make_eval_video_frames.py                       # docs/eval_video_frames.png
    .venv/bin/python scripts/make_eval_video_frames.py --task place-red-in-green --seed 3 --frames 8

The env comes from LeRobot's factory (``make_env`` on ``--env.type=ravens
--env.render_view=front``, which installs the video hooks of ``lerobot_transporter/envs/video.py``)
and the episode runs through ``lerobot.scripts.lerobot_eval.eval_policy``, the function behind
``lerobot-eval``; the policy is the task's scripted oracle (``OraclePolicy``: it asks the env
for ``oracle_action``, so the episode picks and places). The video lands where lerobot-eval puts
it (``<out>/eval_episode_0.mp4``); the PNG shows ``--frames`` frames of it side by side, evenly
spaced in time, each labelled with its time in the video.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_transporter.policy.configuration_transporter import TransporterConfig


class OraclePolicy(PreTrainedPolicy):
    """The task oracle as a LeRobot policy, for a vector env of Ravens envs: ``select_action``
    returns every sub-env's ``oracle_action()`` (a no-op far outside the workspace when it has none)."""

    config_class = TransporterConfig
    name = "ravens_oracle"

    def __init__(self, vec_env):
        super().__init__(TransporterConfig())
        self.vec_env = vec_env
        self._param = torch.nn.Parameter(torch.zeros(1), requires_grad=False)  # a device for LeRobot

    def get_optim_params(self):
        return []

    def reset(self):
        pass

    def forward(self, batch):
        raise NotImplementedError("the oracle is not trained")

    def predict_action_chunk(self, batch, **kwargs):
        return self.select_action(batch)[:, None]

    def select_action(self, batch, **kwargs):
        actions = []
        for action in self.vec_env.call("oracle_action"):
            if action is None:  # nothing left to do: a documented no-op step
                action = np.full(14, 0.0, np.float32)
                action[[0, 7]] = 10.0
                action[[6, 13]] = 1.0
            actions.append(np.asarray(action, np.float32))
        return torch.from_numpy(np.stack(actions))


def run_oracle_eval(task: str, seed: int, videos_dir: Path, view: str = "front", n_episodes: int = 1,
                    n_envs: int = 1, use_async_envs: bool = False) -> dict:
    """Oracle episodes (all filmed) through lerobot_eval.eval_policy; returns its info dict."""
    from lerobot.envs.factory import make_env, make_env_config
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action
    from lerobot.scripts import lerobot_eval
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    cfg = make_env_config("ravens", task=task, heightmap_source="orthographic", render_view=view)
    vec = make_env(cfg, n_envs=n_envs, use_async_envs=use_async_envs)["ravens"][0]
    env_pre, env_post = cfg.get_env_processors()
    pre = PolicyProcessorPipeline(steps=[])
    post = PolicyProcessorPipeline(steps=[], to_transition=policy_action_to_transition,
                                   to_output=transition_to_policy_action)
    try:
        return lerobot_eval.eval_policy(
            vec, OraclePolicy(vec), env_pre, env_post, pre, post,
            n_episodes=n_episodes, max_episodes_rendered=n_episodes, videos_dir=videos_dir, start_seed=seed,
        )
    finally:
        vec.close()


def read_video(path: Path) -> tuple[list[np.ndarray], float]:
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        return frames, float(stream.average_rate)


def frame_grab(frames: list[np.ndarray], fps: float, n: int) -> np.ndarray:
    """``n`` frames evenly spaced from first to last, side by side, each with its time."""
    import cv2

    picks = np.linspace(0, len(frames) - 1, n).round().astype(int)
    panels = []
    for i in picks:
        img = np.ascontiguousarray(frames[i])
        cv2.putText(img, f"t = {i / fps:.2f} s", (12, 36), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (0, 0, 0), 2, cv2.LINE_AA)
        panels.append(img)
    return np.concatenate(panels, axis=1)


def main(argv=None) -> None:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="block-insertion")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--view", default="front", choices=["front", "left", "right"])
    ap.add_argument("--frames", type=int, default=6, help="frames in the grab")
    ap.add_argument("--scale", type=float, default=0.5, help="size of each frame in the PNG (1 = 640x480)")
    ap.add_argument("--out", type=Path, default=Path("outputs/eval_video"), help="lerobot-eval's videos dir")
    ap.add_argument("--png", type=Path, default=Path("docs/eval_video_frames.png"))
    args = ap.parse_args(argv)

    info = run_oracle_eval(args.task, args.seed, args.out, view=args.view)
    video = Path(info["video_paths"][0])
    frames, fps = read_video(video)
    print(f"{video}: {len(frames)} frames of {frames[0].shape} at {fps:g} fps; "
          f"success {info['per_episode'][0]['success']}")
    grab = frame_grab(frames, fps, args.frames)
    if args.scale != 1:
        grab = cv2.resize(grab, None, fx=args.scale, fy=args.scale, interpolation=cv2.INTER_AREA)
    args.png.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.png), grab[..., ::-1])
    print(f"wrote {args.png} ({grab.shape[1]}x{grab.shape[0]})")


if __name__ == "__main__":
    main()
