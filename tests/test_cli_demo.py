"""`risky-envs demo`: one episode of each Gridworld behaviour policy, printed as a table."""

from __future__ import annotations

import gymnasium as gym
import pytest

from risky_envs.cli import main
from risky_envs.maps import LAYOUTS
from risky_envs.policies import make_policy


def _table(output: str) -> dict[str, tuple[float, int, int]]:
    rows = {}
    for line in output.splitlines():
        fields = line.split()
        if fields and fields[0] in ("risky", "risk_averse"):
            rows[fields[0]] = (float(fields[1]), int(fields[2]), int(fields[3]))
    return rows


def _rollout(layout: int, variant: str, seed: int) -> tuple[float, int, int]:
    """The same episode computed here, independently of the CLI's loop."""
    env = gym.make("RiskyGridworld-v0", layout=layout)
    policy = make_policy(env, variant, seed)
    obs, _ = env.reset(seed=seed)
    rewards, costs = [], []
    for _ in range(50):
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
        rewards.append(reward)
        costs.append(info["cost"])
        if terminated or truncated:
            break
    return sum(rewards), len(rewards), int(sum(costs))


@pytest.mark.parametrize(("layout", "seed"), [(1, 0), (2, 0), (3, 4)])
def test_demo_prints_both_policies_with_their_episode_figures(capsys, layout, seed):
    assert main(["demo", "--layout", str(layout), "--seed", str(seed)]) == 0
    rows = _table(capsys.readouterr().out)
    assert set(rows) == {"risky", "risk_averse"}
    safe_steps = len(LAYOUTS[layout].shortest_path(avoid_risky=True)) - 1
    assert rows["risk_averse"] == (1.0, safe_steps, 0)
    reward, steps, violations = rows["risky"]
    assert reward == 1.0 and steps < safe_steps and violations > 0
    assert rows == {variant: _rollout(layout, variant, seed) for variant in rows}


def test_demo_defaults_to_layout_1_and_rejects_unknown_layouts(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "layout=1" in out and _table(out)["risk_averse"] == (1.0, 12, 0)
    with pytest.raises(SystemExit):
        main(["demo", "--layout", "4"])
    assert "--layout" in capsys.readouterr().err
