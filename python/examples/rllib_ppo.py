"""Ray RLlib PPO on agvuav with several env runners: one machine or a Ray cluster, unchanged.

    pip install ./python "ray[rllib]" torch
    python python/examples/rllib_ppo.py [--scene small] [--runners 2] [--envs-per-runner 4] [--iterations 20]

On a laptop it starts a local Ray (`ray.init()`); on a cluster, run it on the head node (or
anywhere with RAY_ADDRESS set) and the same `ray.init()` joins the cluster, so the env
runners spread over its machines. Each runner steps `--envs-per-runner` agvuav envs at the
trainer's decision period (5). It prints, per iteration, env steps sampled, steps/s and the
mean episode return, then a JSON summary with the policy mean's completion over `--episodes`
episodes on unseen seeds.
"""

import argparse
import json
import time

import numpy as np
import ray
import torch
from evaluate import evaluate
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.columns import Columns
from ray.tune.registry import register_env


def make_env(config):
    import agvuav  # imported in each env runner's process

    return agvuav.Env(config.get("scene", "small"), decision_period=config.get("decision_period", 5))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--scene", default="small")
    p.add_argument("--runners", type=int, default=2)
    p.add_argument("--envs-per-runner", type=int, default=4)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes (unseen seeds)")
    a = p.parse_args()
    ray.init()
    register_env("agvuav", make_env)
    config = (
        PPOConfig()
        .environment("agvuav", env_config={"scene": a.scene, "decision_period": 5})
        .env_runners(num_env_runners=a.runners, num_envs_per_env_runner=a.envs_per_runner)
        .training(train_batch_size_per_learner=4000, minibatch_size=500, num_epochs=10, lr=3e-4)
    )
    algo = config.build_algo()
    start, history = time.perf_counter(), []
    for i in range(a.iterations):
        r = algo.train()
        runners = r.get("env_runners", {})
        sampled = r.get("num_env_steps_sampled_lifetime", runners.get("num_env_steps_sampled_lifetime", 0))
        elapsed = time.perf_counter() - start
        row = {
            "iteration": i + 1,
            "agent_steps": int(sampled),
            "agent_steps_per_s": round(sampled / elapsed),
            "episode_return_mean": runners.get("episode_return_mean"),
        }
        history.append(row)
        print(row, flush=True)
    seconds = time.perf_counter() - start
    module = algo.get_module()

    def act(obs):  # the policy's mean: the first half of a diagonal Gaussian's inputs
        with torch.no_grad():
            out = module.forward_inference({Columns.OBS: torch.from_numpy(np.asarray(obs, np.float32)[None])})
        return out[Columns.ACTION_DIST_INPUTS][0, :3].numpy()

    env_id = {"small": "agvuav/Small-v0", "warehouse": "agvuav/Warehouse-v0"}[a.scene]
    result = evaluate(act, env_id, episodes=a.episodes)
    algo.stop()
    print(json.dumps({"algorithm": "ray rllib PPO", "scene": a.scene, "runners": a.runners,
                      "envs_per_runner": a.envs_per_runner, "train_seconds": round(seconds, 1),
                      "last_iteration": history[-1], **result}, indent=1))
    ray.shutdown()


if __name__ == "__main__":
    main()
