"""Completion on unseen seeds, as `agvuav eval` measures it, for any policy function."""

import gymnasium as gym
import numpy as np

import agvuav  # noqa: F401  (registers the envs)


def evaluate(act, env_id: str = "agvuav/Small-v0", episodes: int = 100, first_seed: int = 1000) -> dict:
    """Runs `act(obs) -> action` for `episodes` episodes drawn from seeds `first_seed…` (the
    seeds `agvuav eval --seed 1000` uses; training never draws them) at decision period 5."""
    env = gym.make(env_id, decision_period=5)
    targets = len([n for n in env.unwrapped.obs_names if n.endswith("/collected")])
    every, returns, collisions, lengths, collected = 0, [], [], [], []
    for e in range(episodes):
        obs, _ = env.reset(options={"episode_seed": first_seed + e})
        total, terminated, truncated = 0.0, False, False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(np.clip(act(obs), -1.0, 1.0))
            total += reward
        every += int(terminated)
        returns.append(total)
        collisions.append(info["collisions"])
        lengths.append(info["episode_step"])
        collected.append(info["targets_collected"] / targets)
    return {
        "episodes": episodes,
        # As `agvuav eval` reports it: the mean share of targets collected per episode.
        "completion": float(np.mean(collected)),
        "episodes_with_every_target": every / episodes,
        "mean_return": float(np.mean(returns)),
        "mean_collisions": float(np.mean(collisions)),
        "mean_episode_steps": float(np.mean(lengths)),
    }
