"""agvuav.Env: gymnasium's own checker, the CLI's trajectories, the registry, bad input."""

import json
import struct

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agvuav
from agvuav._agvuav import random_actions

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "env_id", ["agvuav/Small-v0", "agvuav/Warehouse-v0", "agvuav/WarehouseFree-v0", "agvuav/WarehouseShelves-v0", "agvuav/WarehouseWall-v0"]
)
def test_gymnasiums_env_checker_passes(env_id):
    for render_mode in [None, "rgb_array"]:
        env = gym.make(env_id, decision_period=5, render_mode=render_mode).unwrapped
        check_env(env, skip_render_check=render_mode is None)


def test_spaces_follow_the_observation_layout():
    env = agvuav.Env("small")
    assert len(env.obs_names) == env.observation_space.shape[0]
    assert env.obs_names[0] == "agv/ray/00/rack" and env.obs_names[-1] == "episode/progress"
    i = env.obs_names.index("agv/x")
    assert (env.observation_space.low[i], env.observation_space.high[i]) == (-1.0, 1.0)
    assert env.action_space.shape == (3,) and agvuav.ACTION_NAMES == ["agv_accel_x", "agv_accel_y", "uav_accel_z"]
    assert env.action_names == agvuav.ACTION_NAMES
    # A UAV that flies free takes two entries more, its horizontal accelerations.
    free = agvuav.Env("warehouse-free")
    assert free.action_space.shape == (5,)
    assert free.action_names == agvuav.ACTION_NAMES + ["uav_accel_x", "uav_accel_y"]
    assert "uav/carried" in free.obs_names and "uav/carried" not in env.obs_names


def fnv1a(data: bytes, h: int = 0xCBF29CE484222325) -> int:
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def f32_bytes(values) -> bytes:
    return b"".join(struct.pack("<f", v) for v in values)


@pytest.mark.parametrize("scene, steps, ends", [("small", 2500, 2), ("warehouse-free", 1500, 0)])
def test_same_seed_and_actions_give_the_clis_trajectory(run_cli, scene, steps, ends):
    """`agvuav rollout --json` hashes every state, reward and episode end; the Python env
    driven by the same seed and the same random actions must hash the same (on the
    free-flight scene with five action entries too)."""
    seed = 7
    cli = json.loads(run_cli("rollout", "--scene", f"scenes/{scene}.ron", "--policy", "random",
                             "--steps", str(steps), "--seed", str(seed), "--json"))
    env = agvuav.Env(scene, decision_period=1)
    actions = random_actions(seed, steps, env.action_space.shape[0])
    h, total, collisions, episodes, finished = 0xCBF29CE484222325, 0.0, 0, 0, 0
    need_reset = True
    for t in range(steps):
        if need_reset:
            env.reset(seed=seed) if episodes == 0 else env.reset()
            h = fnv1a(f32_bytes(env.state_values()), h)
            episodes += 1
            need_reset = False
        _, reward, terminated, truncated, info = env.step(actions[t])
        h = fnv1a(f32_bytes(env.state_values()), h)
        h = fnv1a(f32_bytes([reward]), h)
        total += reward
        collisions += info["new_collisions"]
        if terminated or truncated:
            h = fnv1a(bytes([int(terminated), int(truncated)]), h)
            finished += 1
            need_reset = True
    assert finished >= ends, "the rollout should cross episode ends"
    assert (episodes, finished, collisions) == (cli["episodes"], cli["finished_episodes"], cli["collisions"])
    assert abs(total - cli["return"]) < 1e-3
    assert f"{h:016x}" == cli["trajectory_hash"]


def test_episode_seed_option_and_seeded_streams_repeat():
    env = agvuav.Env("small")
    first, info = env.reset(seed=11)
    second, _ = env.reset()
    again, info2 = env.reset(seed=11)
    assert np.array_equal(first, again) and info == info2
    assert not np.array_equal(first, second)
    direct, _ = env.reset(options={"episode_seed": info["episode_seed"]})
    assert np.array_equal(first, direct)
    assert info["episode_seed"] == agvuav.derive_seed(11, 0)


def test_decision_period_holds_the_action_and_sums_the_reward():
    held = agvuav.Env("small", decision_period=5)
    single = agvuav.Env("small", decision_period=1)
    held.reset(seed=2)
    single.reset(seed=2)
    action = np.array([0.7, -0.2, 0.4], np.float32)
    obs5, r5, *_rest, info5 = held.step(action)
    singles = [single.step(action) for _ in range(5)]
    assert info5["steps"] == 5 and info5["episode_step"] == 5
    assert np.array_equal(obs5, singles[-1][0]), "the held steps skip the sensors, the last one senses"
    assert abs(r5 - sum(s[1] for s in singles)) < 1e-5


def test_registered_ids_make_envs():
    env = gym.make("agvuav/Warehouse-v0", decision_period=5)
    assert env.unwrapped.scene_name == "warehouse" and env.unwrapped.decision_period == 5
    env.reset(seed=0)
    env.step(env.action_space.sample())
    small = gym.make("agvuav/Small-v0")
    assert small.unwrapped.scene_name == "small"
    vec = gym.make_vec("agvuav/Small-v0", num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=1)
    assert obs.shape == (3, small.observation_space.shape[0])


def test_render_draws_the_floor_plan_top_down():
    env = agvuav.Env("small", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    blue = np.all(frame == (40, 80, 200), axis=2)
    assert 0 < blue.sum() < frame.shape[0] * frame.shape[1] // 20, "the AGV is a small blue square"
    assert agvuav.Env("small").render() is None


def test_bad_arguments_raise_clear_python_exceptions(tmp_path):
    with pytest.raises(FileNotFoundError, match="bundled scene: small, warehouse, warehouse-free"):
        agvuav.Env("no-such-scene")
    broken = tmp_path / "broken.ron"
    broken.write_text((REPO / "scenes/small.ron").read_text().replace("max_steps: 1000", "max_steps: -3"))
    with pytest.raises(ValueError, match="broken.ron"):
        agvuav.Env(str(broken))
    with pytest.raises(ValueError, match="decision_period"):
        agvuav.Env("small", decision_period=0)
    with pytest.raises(ValueError, match="render_mode"):
        agvuav.Env("small", render_mode="human")
    # The envs are single-agent: a scene with two coalitions is refused, saying why.
    two = str(REPO / "scenes/warehouse-2x.ron")
    with pytest.raises(ValueError, match="2 coalitions"):
        agvuav.Env(two)
    with pytest.raises(ValueError, match="2 coalitions"):
        agvuav.VectorEnv(two, num_envs=2)
    # A scene whose UAV flies free takes a five-entry action: three are refused, naming them.
    free = agvuav.Env(str(REPO / "scenes/warehouse-free.ron"))
    free.reset(seed=0)
    with pytest.raises(ValueError, match="uav_accel_y"):
        free._raw.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        free.step(np.zeros(3, np.float32))
    env = agvuav.Env("small")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3, np.float32))
    env.reset(seed=0)
    for bad in [np.zeros(2), np.zeros((1, 3)), [0.0, 0.0, 0.0, 0.0]]:
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    for value in [np.nan, np.inf, -np.inf]:
        with pytest.raises(ValueError, match="finite"):
            env.step([0.0, value, 0.0])
    with pytest.raises((TypeError, ValueError)):
        env.step(["a", "b", "c"])
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"layout": 3})
    with pytest.raises(gym.error.Error, match="greater or equal to zero"):
        env.reset(seed=-1)
    with pytest.raises(OverflowError):
        env.reset(seed=2**64)
    env.reset(seed=0)
    obs, *_ = env.step([0.0, 0.0, 0.0])
    assert np.isfinite(obs).all(), "the env still works after the refused calls"


def test_stepping_after_an_episode_ends_asks_for_reset():
    env = agvuav.Env("small", decision_period=50)
    env.reset(seed=4)
    truncated = False
    for _ in range(100):
        *_, terminated, truncated, info = env.step([0.0, 0.0, 0.0])
        if terminated or truncated:
            break
    assert truncated and info["episode_step"] == env.max_episode_steps
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0, 0.0, 0.0])
