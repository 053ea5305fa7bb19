"""Env steps per second from Python (agvuav.VectorEnv, random actions) beside
`agvuav bench env` (the Rust figure the issue compares with), in one run on this machine.

    python python/bench/vector_throughput.py [--scene warehouse] [--envs 16] [--period 5] [--seconds 2] [--rounds 7]

Needs the package built in release (`pip install ./python`) and the release CLI
(`cargo build --release --no-default-features`; or --agvuav PATH). Prints one JSON object.
"""

import argparse
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

import agvuav
from agvuav._agvuav import bench_rust_vectorized

REPO = Path(__file__).resolve().parents[2]


def python_rate(scene: str, envs: int, period: int, seconds: float, copy: bool) -> float:
    env = agvuav.VectorEnv(scene, num_envs=envs, decision_period=period, copy=copy)
    env.reset(seed=2)
    rng = np.random.default_rng(1)
    batch = rng.uniform(-1, 1, size=(64, envs, 3)).astype(np.float32)
    for k in range(20):  # warm-up: pages, caches, rayon's threads
        env.step(batch[k % 64])
    steps, k = 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, _, _, info = env.step(batch[k % 64])
        steps += int(info["steps"].sum()) if "steps" in info else 0
        k += 1
    return steps / (time.perf_counter() - start)


def single_rate(scene: str, seconds: float) -> float:
    env = agvuav.Env(scene)
    env.reset(seed=1)
    actions = np.random.default_rng(1).uniform(-1, 1, size=(1024, 3)).astype(np.float32)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        *_, terminated, truncated, _ = env.step(actions[steps % 1024])
        steps += 1
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="warehouse")
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--period", type=int, default=5)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--rounds", type=int, default=7)
    target = Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/agvuav/target"))
    p.add_argument("--agvuav", default=str(target / "release" / "agvuav"))
    a = p.parse_args()
    scene_file = a.scene if a.scene.endswith(".ron") else f"scenes/{a.scene}.ron"
    # The CLI's own figure once, for reference; then the same Rust code (`bench env`'s
    # vectorized loop) and the Python vector env in the same process, interleaved in short
    # blocks with medians: this machine's speed drifts by ±20 % within a minute.
    cli = json.loads(subprocess.run(
        [a.agvuav, "bench", "env", "--scene", scene_file, "--envs", str(a.envs), "--period", str(a.period),
         "--seconds", str(a.seconds), "--json"],
        cwd=REPO, check=True, capture_output=True, text=True).stdout)
    rust, no_copy, copied, single = [], [], [], []
    for _ in range(a.rounds):
        rust.append(bench_rust_vectorized(a.scene, a.envs, a.period, a.seconds))
        no_copy.append(python_rate(a.scene, a.envs, a.period, a.seconds, copy=False))
        copied.append(python_rate(a.scene, a.envs, a.period, a.seconds, copy=True))
    for _ in range(a.rounds):
        single.append(single_rate(a.scene, a.seconds))
    rust_vec = float(np.median(rust))
    rust_single = cli["single_env_steps_per_s"]
    no_copy, copied, single = (float(np.median(x)) for x in (no_copy, copied, single))
    print(json.dumps({
        "scene": a.scene, "envs": a.envs, "period": a.period, "cores": os.cpu_count(),
        "rounds": a.rounds,
        "seconds_each": a.seconds,
        "cli_bench_env_vectorized_steps_per_s": round(cli["vectorized_steps_per_s"]),
        "rust_vectorized_steps_per_s": round(rust_vec),
        "python_vector_env_steps_per_s": round(no_copy),
        "python_vector_env_copy_steps_per_s": round(copied),
        "ratio_python_over_rust": round(no_copy / rust_vec, 3),
        "ratio_with_copy": round(copied / rust_vec, 3),
        "cli_single_env_steps_per_s": round(rust_single),
        "python_single_env_period_1_steps_per_s": round(single),
        "ratio_single": round(single / rust_single, 3),
    }, indent=1))


if __name__ == "__main__":
    main()
