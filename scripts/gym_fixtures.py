#!/usr/bin/env python3
"""Golden trajectories of Pendulum-v1 and MountainCarContinuous-v0 from the real gymnasium,
for tests/fixtures/gym-*.json: each episode's initial state (gymnasium's own seeded reset),
the actions applied (seeded random ones, partly outside the bounds to exercise the clipping,
and for the car one energy-pumping episode that reaches the goal) and what gymnasium
returned. The Rust ports in src/gym.rs must match them to 1e-5.

    pip install gymnasium==1.1.1 numpy
    python3 scripts/gym_fixtures.py
"""
import json
import os

import gymnasium as gym
import numpy as np

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures")


def record(env_id, episodes, action_bound, pump=False):
    env = gym.make(env_id)
    rng = np.random.default_rng(12345)
    out = []
    for seed, kind in episodes:
        obs, _ = env.reset(seed=seed)
        state = [float(x) for x in env.unwrapped.state]
        rec = {"seed": seed, "kind": kind, "initial_state": state, "initial_obs": obs.tolist(),
               "actions": [], "obs": [], "rewards": [], "terminated": [], "truncated": []}
        done = False
        while not done:
            if kind == "pump":
                velocity = float(env.unwrapped.state[1])
                a = np.array([1.0 if velocity >= 0 else -1.0], dtype=np.float32)
            else:
                a = rng.uniform(-action_bound, action_bound, size=(1,)).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step(a)
            rec["actions"].append([float(a[0])])
            rec["obs"].append([float(x) for x in obs])
            rec["rewards"].append(float(reward))
            rec["terminated"].append(bool(terminated))
            rec["truncated"].append(bool(truncated))
            done = terminated or truncated
        out.append(rec)
    return {"env": env_id, "gymnasium": gym.__version__, "numpy": np.__version__, "episodes": out}


def main():
    os.makedirs(OUT, exist_ok=True)
    fixtures = {
        "gym-pendulum.json": record("Pendulum-v1", [(0, "random"), (1, "random"), (2, "random")], 2.5),
        "gym-mountain-car-continuous.json": record(
            "MountainCarContinuous-v0", [(0, "random"), (1, "pump"), (2, "pump")], 1.2),
    }
    for name, data in fixtures.items():
        with open(os.path.join(OUT, name), "w") as f:
            json.dump(data, f)
        lens = [len(e["actions"]) for e in data["episodes"]]
        print(name, data["gymnasium"], "episode lengths", lens)


if __name__ == "__main__":
    main()
