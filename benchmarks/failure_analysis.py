"""Why a trained policy loses reward: which step of an episode fails, and how.

Runs a checkpoint (this project's policies, or LeRobot's ACT and Diffusion Policy through their
saved processors) on test episodes (seeds 1000+, the env's test split, as ``lerobot-eval``; or,
with ``--split train --seed 1000000 --seed-step 2``, on the scenes of its training demos) and
classifies every step by what happened:

* ``rewarded``: the step raised the total reward;
* ``refused``: the action was outside the workspace (a no-op step);
* ``pick missed``: no movable object under the pick point (the suction has nothing to lift);
* ``place wrong``: the pick was on an object but the step earned nothing (placed off target,
  or on the wrong target, or knocked something over).

Each episode also keeps its steps' rewards, and the summary splits them into what the rewarded
steps gained and what the steps that lowered the total took back (a task whose reward counts
what is in a zone, as palletizing-boxes, loses reward when a step moves boxes out of it).

Beside it, for the first action of each episode (the one state the policy and the oracle share),
the distance of the policy's pick and place from the oracle's, and its place yaw error, as the
paper's appendix measures pose errors.

    python benchmarks/failure_analysis.py --checkpoint outputs/sample_efficiency/towers-of-hanoi/n10_rot180/train/checkpoints/002000/pretrained_model \\
        --task towers-of-hanoi --episodes 20 --out benchmarks/results/failures_towers-of-hanoi_n10.md

With a push task (sweeping-piles) every step is a push: "pick missed" does not apply and is
never counted.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from collections import Counter, defaultdict
from pathlib import Path

OUTCOMES = ("rewarded", "refused", "pick missed", "place wrong")


def classify(reward: float, action_error: str, pick_on_object: bool | None) -> str:
    """One step's outcome (see the module docstring); ``pick_on_object`` None = a push task."""
    if reward > 1e-6:
        return "rewarded"
    if action_error:
        return "refused"
    if pick_on_object is False:
        return "pick missed"
    return "place wrong"


#: Pixels around a pick point searched for an object: the suction cup's radius (about 1 cm) at
#: 3.125 mm per pixel, so a pick on an object's edge counts as on it.
PICK_RADIUS_PX = 3


def bodies_near(segmentation, bounds, pixel_size, xy, radius: int = PICK_RADIUS_PX) -> set[int]:
    """The body ids the top-down segmentation shows within ``radius`` pixels of world point ``xy``
    (empty off the map)."""
    from lerobot_transporter.geometry import xyz_to_pix

    row, col = xyz_to_pix(xy, bounds=bounds, pixel_size=pixel_size, clip=False)
    h, w = segmentation.shape
    r0, r1, c0, c1 = max(row - radius, 0), min(row + radius + 1, h), max(col - radius, 0), min(col + radius + 1, w)
    if r0 >= r1 or c0 >= c1:
        return set()
    return {int(b) for b in set(segmentation[r0:r1, c0:c1].ravel().tolist())}


def summarize(episodes: list[dict]) -> dict:
    """Per step index: how many episodes reached it and each outcome's count; first-action errors."""
    by_step: dict[int, Counter] = defaultdict(Counter)
    for ep in episodes:
        for k, outcome in enumerate(ep["outcomes"]):
            by_step[k][outcome] += 1
    firsts = [ep["first"] for ep in episodes if ep.get("first")]

    def med(key):
        vals = [f[key] for f in firsts if f.get(key) is not None]
        return None if not vals else round(statistics.median(vals), 1)

    total = Counter(o for ep in episodes for o in ep["outcomes"])
    rewards = [ep["rewards"] for ep in episodes if "rewards" in ep]  # reports written before it lack them

    def per_episode(pick):
        return round(statistics.fmean(sum(pick(r) for r in rs) for rs in rewards), 4) if rewards else None

    return {
        "episodes": len(episodes),
        "mean_total_reward": round(statistics.fmean(ep["total_reward"] for ep in episodes), 4) if episodes else None,
        "completed": sum(ep["total_reward"] > 0.99 for ep in episodes),
        "outcomes": {o: total.get(o, 0) for o in OUTCOMES},
        "by_step": {k: {o: c.get(o, 0) for o in OUTCOMES} for k, c in sorted(by_step.items())},
        "first_action": {"pick_error_mm": med("pick_error_mm"), "place_error_mm": med("place_error_mm"),
                         "place_given_pick_error_mm": med("place_given_pick_error_mm"),
                         "place_yaw_error_deg": med("place_yaw_error_deg"),
                         "same_object_as_oracle": sum(bool(f.get("same_object")) for f in firsts)},
        "reward_per_episode": {"gained": per_episode(lambda r: max(r, 0.0)), "lost": per_episode(lambda r: -min(r, 0.0)),
                               "steps_lowering": per_episode(lambda r: float(r < -1e-6))},
    }  # fmt: skip


def load_checkpoint(path: Path, device: str):
    """Any of this project's policies (the Transporter, the baselines) or a LeRobot-native one (ACT, Diffusion Policy) from a pretrained_model
    directory, by the ``type`` in its config.json (LeRobot's ``get_policy_class``), in eval mode."""
    from lerobot.policies.factory import get_policy_class

    import lerobot_transporter.baselines  # noqa: F401  (registers the baselines' policy types)
    import lerobot_transporter.policy  # noqa: F401  (registers "transporter")

    kind = json.loads((path / "config.json").read_text()).get("type")
    policy = get_policy_class(kind).from_pretrained(str(path))
    policy.to(device)
    policy.eval()
    return policy


def native_processors(path: Path, policy):
    """(pre-, post-processor) that LeRobot saved beside a LeRobot-native policy's checkpoint (ACT,
    Diffusion Policy: normalisation, batching, device), loaded as ``lerobot-eval`` loads them;
    None for this project's policies, which read the env's maps or state directly."""
    if type(policy).__module__.startswith("lerobot_transporter"):
        return None
    from lerobot.policies.factory import make_pre_post_processors

    return make_pre_post_processors(policy.config, pretrained_path=str(path),
                                    preprocessor_overrides={"device_processor": {"device": str(policy.config.device)}})


def _batched(obs):
    """An env observation with a leading batch axis of 1 on every array (nested dicts kept)."""
    import numpy as np

    return {k: _batched(v) if isinstance(v, dict) else np.asarray(v)[None] for k, v in obs.items()}


def reads_state(policy) -> bool:
    """Whether the policy acts on ``observation.environment_state`` (the GT-State MLPs) rather
    than on the top-down maps."""
    return hasattr(policy.config, "state_key")


def policy_action(policy, obs, processors=None):
    """The policy's action (a numpy vector in the schema's layout) on one env observation (built
    with ``include_state=True`` for a policy that :func:`reads_state`). With ``processors``
    (:func:`native_processors`), the observation takes ``lerobot-eval``'s path: LeRobot's
    ``preprocess_observation``, the pre-processor, ``select_action``, the post-processor."""
    import torch

    from lerobot_transporter.schema import OBS_ENV_STATE
    from lerobot_transporter.viz.qmaps import observation_batch
    from lerobot_transporter.viz.wrapper import split_observation

    if processors is not None:
        from lerobot.envs.utils import preprocess_observation

        pre, post = processors
        batch = preprocess_observation(_batched(obs))
        batch["task"] = [""]
        with torch.inference_mode():
            action = policy.select_action(pre(batch))
        return post(action)[0].cpu().numpy()
    if reads_state(policy):
        dev = next(policy.parameters()).device
        batch = {policy.config.state_key: torch.as_tensor(obs[OBS_ENV_STATE], dtype=torch.float32)[None].to(dev)}
    else:
        color, height, _, _ = split_observation(obs)
        batch = observation_batch(policy, color, height)
    with torch.no_grad():
        return policy.select_action(batch)[0].cpu().numpy()


def place_given_pick_error(env, pick, place, bodies: set[int]) -> float | None:
    """Distance [m] from ``place`` to the place its own ``pick`` implies: the first goal's object
    under the pick, carried to the goal target nearest ``place`` (the oracle's
    ``place_pose_for``). It separates a place that is wrong for the pick made from one that only
    differs from the oracle's because the pick point differs (the stochastic oracle picks anywhere
    on the object). None when the pick is on no object of the first goal."""
    import numpy as np

    task = env.ravens_task
    if not task.goals:
        return None
    goal = task.goals[0]
    for body, _ in goal.objects:
        if body in bodies:
            target = min(goal.targets, key=lambda t: float(np.linalg.norm(np.asarray(t[0])[:2] - place.position[:2])))
            want = task.place_pose_for(env, body, (pick.position, pick.quaternion), target)
            return float(np.linalg.norm(np.asarray(want[0])[:2] - place.position[:2]))
    return None


def check_args(ap: argparse.ArgumentParser, args) -> None:
    """The checks every probe of a checkpoint shares: at least one episode, a pretrained_model dir."""
    if args.episodes < 1:
        ap.error(f"--episodes: expected at least 1, got {args.episodes}")
    if not (args.checkpoint / "config.json").is_file():
        ap.error(f"--checkpoint: {args.checkpoint} has no config.json (expected a pretrained_model directory)")


def write_report(out: Path | None, text: str, summary: dict, episodes: list[dict]) -> None:
    """Print the markdown report; with ``out``, write it there and every episode as JSON beside it."""
    print(text)
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
        out.with_suffix(".json").write_text(json.dumps({"summary": summary, "episodes": episodes}, indent=1) + "\n")


def run_episodes(args) -> list[dict]:
    import gymnasium as gym
    import numpy as np
    import torch

    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.envs.tasks.base import TASK_BOUNDS
    from lerobot_transporter.geometry import yaw_from_quat
    from lerobot_transporter.schema import PIXEL_SIZE, decode_action
    policy = load_checkpoint(args.checkpoint, args.device)
    processors = native_processors(args.checkpoint, policy)
    env = gym.make(gym_id(args.task), heightmap_source=args.heightmap_source, split=args.split,
                   include_state=reads_state(policy))
    push = env.unwrapped.ravens_task.primitive == "push"
    episodes = []
    try:
        for i in range(args.episodes):
            seed = args.seed + i * args.seed_step
            obs, info = env.reset(seed=seed)
            policy.reset()
            # the same draws for the same episode (policies that sample, e.g. the GT-State MLP's mixture)
            torch.manual_seed(seed)
            ep = {"seed": seed, "outcomes": [], "rewards": [], "first": None, "total_reward": 0.0}
            done = False
            while not done:
                u = env.unwrapped
                action = policy_action(policy, obs, processors)
                pick, place = decode_action(action)
                seg = u.render_oracle()[2]
                movable = set(u.world.movable_bodies())
                under = bodies_near(seg, TASK_BOUNDS, PIXEL_SIZE, pick.position[:2]) & movable
                on_object = None if push else bool(under)
                if ep["first"] is None:
                    oracle = u.oracle_action()
                    if oracle is not None:
                        o_pick, o_place = decode_action(np.asarray(oracle))
                        yaw = abs(math.remainder(yaw_from_quat(place.quaternion) - yaw_from_quat(o_place.quaternion),
                                                 2 * math.pi))
                        given = None if push else place_given_pick_error(u, pick, place, under)
                        ep["first"] = {
                            "pick_error_mm": 1000 * float(np.linalg.norm(pick.position[:2] - o_pick.position[:2])),
                            "place_given_pick_error_mm": None if given is None else 1000 * given,
                            "place_error_mm": 1000 * float(np.linalg.norm(place.position[:2] - o_place.position[:2])),
                            "place_yaw_error_deg": math.degrees(yaw),
                            "same_object": bool(under & bodies_near(seg, TASK_BOUNDS, PIXEL_SIZE, o_pick.position[:2])),
                        }  # fmt: skip
                obs, reward, terminated, truncated, info = env.step(action)
                ep["outcomes"].append(classify(reward, info.get("action_error", ""), on_object))
                ep["rewards"].append(round(float(reward), 6))
                done = terminated or truncated
            ep["total_reward"] = float(info["total_reward"])
            episodes.append(ep)
            print(json.dumps(ep), flush=True)
    finally:
        env.close()
    return episodes


def markdown(summary: dict, args, cpu: str) -> str:
    f = summary["first_action"]
    lines = [f"# Failure analysis: {args.task}", "",
             f"`{args.command}`", "",
             f"Checkpoint `{args.checkpoint}`; {summary['episodes']} {args.split} episodes (seeds {args.seed}+"
             f"{'' if args.seed_step == 1 else f' in steps of {args.seed_step}'}, "
             f"{args.heightmap_source} heightmaps); CPU: {cpu}.", "",
             f"Mean total reward {100 * summary['mean_total_reward']:.1f}, {summary['completed']} of "
             f"{summary['episodes']} episodes completed.", "",
             "| step | episodes | " + " | ".join(OUTCOMES) + " |", "|---" * (2 + len(OUTCOMES)) + "|"]  # fmt: skip
    for k, c in summary["by_step"].items():
        lines.append(f"| {int(k) + 1} | {sum(c.values())} | " + " | ".join(str(c[o]) for o in OUTCOMES) + " |")
    lines.append("| all | " + str(sum(summary["outcomes"].values())) + " | "
                 + " | ".join(str(summary["outcomes"][o]) for o in OUTCOMES) + " |")
    lines += ["", f"First action against the oracle's (medians): pick {f['pick_error_mm']} mm, place "
              f"{f['place_error_mm']} mm, place yaw {f['place_yaw_error_deg']} deg; place against the place its own "
              f"pick implies {f.get('place_given_pick_error_mm')} mm; the pick is on the oracle's "
              f"object in {f['same_object_as_oracle']} of {summary['episodes']} episodes (multi-object tasks "
              "have several right picks, so a different object is not by itself an error).", ""]
    split = reward_split(summary)
    if split:
        lines += [split, ""]
    return "\n".join(lines)


def reward_split(summary: dict) -> str | None:
    """One sentence: the reward the rewarded steps gained and what the steps that lowered the
    total took back, per episode; None for a report written before the per-step rewards."""
    r = summary.get("reward_per_episode") or {}
    if r.get("gained") is None:
        return None
    return (f"Reward per episode (means, x100): the rewarded steps gained {100 * r['gained']:.1f} and "
            f"{r['steps_lowering']:.1f} steps that lowered the total took back {100 * r['lost']:.1f}.")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, required=True, help="a pretrained_model directory")
    ap.add_argument("--task", required=True)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1000, help="first seed (default: lerobot-eval's first test seed)")
    ap.add_argument("--seed-step", type=int, default=1,
                    help="seed increment between episodes (2 with --split train --seed 1000000: the scenes of a "
                         "ravens-record train recording, docs/datasets.md)")
    ap.add_argument("--split", default="test", choices=["train", "val", "test"],
                    help="the env's object split (test: lerobot-eval's; train: the demos' scenes, to tell a policy "
                         "that never fitted its demos from one that fitted them and does not generalise)")
    ap.add_argument("--heightmap-source", default="orthographic", choices=["cameras", "orthographic"])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=None, help="markdown report (a .json with every episode beside it)")
    return ap


def main(argv=None) -> None:
    import sys

    from lerobot_transporter.machine import cpu_model

    ap = build_parser()
    args = ap.parse_args(argv)
    check_args(ap, args)
    if args.seed_step < 1:
        ap.error(f"--seed-step: expected at least 1, got {args.seed_step}")
    args.command = "python benchmarks/failure_analysis.py " + " ".join(argv if argv is not None else sys.argv[1:])
    episodes = run_episodes(args)
    summary = summarize(episodes)
    write_report(args.out, markdown(summary, args, cpu_model()), summary, episodes)


if __name__ == "__main__":
    main()
