"""The engine's overhead: one tiny study, locally (`agvuav experiment --jobs 2`) and on a
two-node Ray cluster on this machine (a head and a second node of one CPU each, as
python/tests/test_ray_study.py makes one), alternated; prints the wall times and checks that
both give the same evaluations, run for run.

    python python/bench/ray_study.py [--rounds 2] [--steps 7680] [--agvuav PATH]

Needs the package with Ray (`pip install "./python[ray]"`) and the CLI (default: the debug
build in the target folder, as the tests use). Prints one JSON object.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ray.cluster_utils import Cluster

REPO = Path(__file__).resolve().parents[2]


def study(out: Path, steps: int) -> list[str]:
    return [
        "--scene", "scenes/small.ron", "--models", "ppo,ppo-cma", "--seeds", "2",
        "--configs", "configs/ci", "--steps", str(steps), "--demo-sizes", "none",
        "--episodes", "3", "--gym-iterations", "1", "--out", str(out),
    ]  # fmt: skip


def timed(cmd: list[str]) -> float:
    start = time.monotonic()
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True,
                          env=dict(os.environ, AGVUAV_PYTHON=sys.executable))  # fmt: skip
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{done.stderr}")
    return time.monotonic() - start


def evals(out: Path) -> dict:
    return {p.parent.name: json.loads(p.read_text()) for p in sorted((out / "runs").glob("*/eval.json"))}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=7680)
    parser.add_argument("--agvuav")
    args = parser.parse_args()
    target = Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/agvuav/target"))
    binary = args.agvuav or str(target / "debug" / "agvuav")
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    local, ray_s, same = [], [], True
    try:
        for _ in range(args.rounds):
            with tempfile.TemporaryDirectory() as tmp:
                a, b = Path(tmp) / "local", Path(tmp) / "ray"
                local.append(timed([binary, "experiment", *study(a, args.steps), "--jobs", "2"]))
                ray_s.append(timed([binary, "experiment", "--ray", cluster.address, *study(b, args.steps)]))
                same = same and evals(a) == evals(b)
    finally:
        cluster.shutdown()
    print(json.dumps({
        "local_s": local,
        "ray_two_nodes_s": ray_s,
        "median_overhead_s": statistics.median(r - l for r, l in zip(ray_s, local)),
        "same_evaluations": same,
    }))


if __name__ == "__main__":
    main()
