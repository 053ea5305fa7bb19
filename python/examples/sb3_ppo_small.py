"""Stable-Baselines3 PPO on agvuav's small scene, then an evaluation on unseen seeds.

    pip install ./python stable-baselines3 torch    # torch: the CPU wheel is enough
    python python/examples/sb3_ppo_small.py [--timesteps 200000] [--envs 8] [--out sb3-small]

SB3's PPO with its defaults (a 64×64 tanh MLP) on `agvuav/Small-v0` at the trainer's decision
period (5 env steps per action). It prints agent steps per second while training, then
completion (the share of targets collected, as `agvuav eval` reports it), return and
collisions over `--episodes` episodes on seeds from 1000 (never
trained on). Compare them with `agvuav eval --random --decision-period 5` and with
`agvuav train --algo ppo-cma-gail` in docs/python.md.
"""

import argparse
import json
import time

from evaluate import evaluate
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import agvuav  # noqa: F401  (registers agvuav/Small-v0)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--timesteps", type=int, default=200_000, help="agent steps (x5 env steps)")
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="sb3-small")
    a = p.parse_args()
    venv = make_vec_env("agvuav/Small-v0", n_envs=a.envs, seed=a.seed, env_kwargs={"decision_period": 5})
    model = PPO("MlpPolicy", venv, seed=a.seed, verbose=0, device="cpu")
    start = time.perf_counter()
    model.learn(total_timesteps=a.timesteps)
    seconds = time.perf_counter() - start
    model.save(a.out)
    result = {
        "algorithm": "stable-baselines3 PPO (defaults)",
        "timesteps": a.timesteps,
        "env_steps": a.timesteps * 5,
        "train_seconds": round(seconds, 1),
        "agent_steps_per_s": round(a.timesteps / seconds),
        **evaluate(lambda obs: model.predict(obs, deterministic=True)[0], episodes=a.episodes),
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
