"""agvuav.parallel_env: PettingZoo's own API test, the CLI's trajectories on a scene with
two coalitions, and bad input."""

import json

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import agvuav
from agvuav._agvuav import random_actions

from test_env import f32_bytes, fnv1a


def test_pettingzoos_parallel_api_test_passes():
    env = agvuav.parallel_env("warehouse-2x", decision_period=5)
    assert env.possible_agents == ["coalition_0", "coalition_1"]
    parallel_api_test(env, num_cycles=300)
    # A one-coalition scene is one agent.
    single = agvuav.parallel_env("small", decision_period=20)
    parallel_api_test(single, num_cycles=100)
    assert single.possible_agents == ["coalition_0"]


def test_same_seed_and_actions_give_the_clis_team_trajectory(run_cli):
    """`agvuav rollout` drives every coalition of a team scene from one random stream,
    coalition after coalition, and hashes every coalition's state and reward; the
    ParallelEnv driven by the same seed and actions must hash the same."""
    steps, seed = 1500, 5
    cli = json.loads(run_cli("rollout", "--scene", "scenes/warehouse-2x.ron", "--policy", "random",
                             "--steps", str(steps), "--seed", str(seed), "--json"))
    env = agvuav.parallel_env("warehouse-2x", decision_period=1)
    n, k = len(env.possible_agents), env.action_space("coalition_0").shape[0]
    actions = random_actions(seed, steps * n, k).reshape(steps, n, k)
    h, total, collisions = 0xCBF29CE484222325, 0.0, 0
    env.reset(seed=seed)
    h = fnv1a(f32_bytes(env.state_values()), h)
    for t in range(steps):
        _, rewards, terminations, truncations, infos = env.step(
            {agent: actions[t, i] for i, agent in enumerate(env.possible_agents)})
        h = fnv1a(f32_bytes(env.state_values()), h)
        h = fnv1a(f32_bytes([rewards[a] for a in env.possible_agents]), h)
        total += sum(rewards.values())
        collisions += sum(info["new_collisions"] for info in infos.values())
        assert not any(terminations.values()) and not any(truncations.values())
    assert collisions == cli["collisions"] and cli["episodes"] == 1
    assert abs(total - cli["return"]) < 1e-2
    assert f"{h:016x}" == cli["trajectory_hash"]


def test_the_episode_ends_for_every_agent_and_bad_input_raises():
    env = agvuav.parallel_env("warehouse-2x", decision_period=5)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    observations, infos = env.reset(seed=3)
    assert set(observations) == set(env.possible_agents)
    assert observations["coalition_0"].shape == env.observation_space("coalition_0").shape
    assert "coalition/+1/dx" in env.obs_names
    # Each coalition sees the other at the opposite offset.
    i = env.obs_names.index("coalition/+1/dx")
    assert abs(observations["coalition_0"][i] + observations["coalition_1"][i]) < 1e-6
    with pytest.raises(ValueError, match="shape"):
        env.step({"coalition_0": np.zeros(5, np.float32)})
    with pytest.raises(KeyError, match="coalition_7"):
        env.step({"coalition_7": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match="finite"):
        env.step({"coalition_1": np.array([0.0, np.nan, 0.0], np.float32)})
    # A left-out agent stands still; the episode runs to its step limit for both.
    steps = 0
    while env.agents:
        _, _, terminations, truncations, infos = env.step({"coalition_0": np.ones(3, np.float32)})
        steps = infos["coalition_0"]["episode_step"]
    assert truncations == {"coalition_0": True, "coalition_1": True}
    assert steps == env.max_episode_steps
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"coalition_0": np.zeros(3, np.float32)})
