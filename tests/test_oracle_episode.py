"""run_oracle_episode: the shared oracle loop, on a scripted stand-in env (no simulator)."""

from __future__ import annotations

from types import SimpleNamespace

from lerobot_transporter.envs.oracle_episode import run_oracle_episode


class ScriptedEnv:
    """An env whose oracle offers ``actions`` (None = gives up) and whose episode ends after ``length`` steps."""

    def __init__(self, actions, length):
        self.actions, self.length, self.t, self.seeds = list(actions), length, 0, []
        self.unwrapped = SimpleNamespace(oracle_action=lambda: self.actions[self.t] if self.t < len(self.actions)
                                         else None)

    def reset(self, seed=None):
        self.seeds.append(seed)
        self.t = 0
        return {"t": 0}, {"is_success": False}

    def step(self, action):
        self.t += 1
        done = self.t >= self.length
        return {"t": self.t}, 0.5, done, False, {"is_success": done, "action": action}


def test_the_episode_runs_to_its_end_and_every_observation_is_seen():
    env, seen = ScriptedEnv(["a", "b"], length=2), []
    ep = run_oracle_episode(env, 7, on_obs=seen.append)
    assert env.seeds == [7]
    assert (ep.total_reward, ep.steps, ep.gave_up, ep.success) == (1.0, 2, False, True)
    assert [o["t"] for o in seen] == [0, 1, 2] and ep.first_obs == {"t": 0} and ep.last_obs == {"t": 2}
    assert ep.info["action"] == "b"


def test_an_oracle_that_gives_up_stops_the_episode_and_says_so():
    ep = run_oracle_episode(ScriptedEnv(["a", None, "c"], length=3), 0)
    assert (ep.total_reward, ep.steps, ep.gave_up, ep.success) == (0.5, 1, True, False)
    nothing = run_oracle_episode(ScriptedEnv([None], length=3), 0)
    assert nothing.steps == 0 and nothing.last_obs is nothing.first_obs and nothing.info == {"is_success": False}


def test_ravens_oracle_reports_each_episode_and_saves_its_frames(tmp_path, capsys):
    """The ravens-oracle CLI on one block-insertion episode: a JSON line with the oracle's full
    reward, and one PNG per observation (the reset's and each step's)."""
    import json

    from lerobot_transporter.scripts.run_oracle import main

    assert main(["--task", "block-insertion", "--episodes", "1", "--heightmap-source", "orthographic", "--json",
                 "--save-frames", str(tmp_path)]) == 0
    record = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert record["total_reward"] > 0.99 and record["steps"] >= 1
    frames = sorted((tmp_path / f"block-insertion_seed{record['seed']}").glob("step*.png"))
    assert len(frames) == record["steps"] + 1
