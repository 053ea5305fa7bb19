"""`agvuav experiment --ray` on a real two-node Ray cluster on this machine (a head and a
second node with its own CPU, as Ray's own tests make one with ray.cluster_utils.Cluster):
a node lost mid-run and a killed driver lose nothing, and the study's results equal a local
`agvuav experiment` of the same study, run for run."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ray.cluster_utils import Cluster

from conftest import REPO

# Two seeds of two models on the small room, the CI configs: long enough
# for checkpoints (every 2 of the 6 iterations of 1,280 env steps), short enough for CI.
RUNS = ["ppo-s0", "ppo-s1", "ppo-cma-s0", "ppo-cma-s1"]


def study_args(out: Path) -> list[str]:
    return [
        "--scene", "scenes/small.ron", "--models", "ppo,ppo-cma", "--seeds", "2",
        "--configs", "configs/ci", "--steps", "7680", "--demo-sizes", "none",
        "--episodes", "3", "--gym-iterations", "1", "--out", str(out),
    ]  # fmt: skip


@pytest.fixture(scope="module")
def local_study(agvuav_bin, tmp_path_factory) -> Path:
    """The same study run locally, the reference the cluster's results must equal."""
    out = tmp_path_factory.mktemp("local") / "study"
    start = time.monotonic()
    done = subprocess.run(
        [str(agvuav_bin), "experiment", *study_args(out), "--jobs", "2"],
        cwd=REPO, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    print(f"\nlocal study: {time.monotonic() - start:.1f} s", file=sys.stderr)
    return out


@pytest.fixture()
def cluster():
    # A lost node is declared dead after ~3 s of failed health checks (Ray's default ~30 s).
    health = {"health_check_period_ms": 1000, "health_check_timeout_ms": 1000, "health_check_failure_threshold": 3}
    made = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "_system_config": health})
    yield made
    made.shutdown()


def driver(agvuav_bin, address: str, out: Path) -> subprocess.Popen:
    """`agvuav experiment --ray ADDRESS …`, as a user runs it."""
    return subprocess.Popen(
        [str(agvuav_bin), "experiment", "--ray", address, *study_args(out)],
        cwd=REPO, env=dict(os.environ, AGVUAV_PYTHON=sys.executable),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def status(out: Path) -> dict:
    try:
        return json.loads((out / "ray-status.json").read_text())["tasks"]
    except (OSError, ValueError, KeyError):
        return {}


def wait_for(what, condition, proc: subprocess.Popen, seconds: float = 600):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        found = condition()
        if found:
            return found
        if proc.poll() is not None:
            pytest.fail(f"the driver ended (exit {proc.returncode}) before {what}:\n{proc.stderr.read()}")
        time.sleep(0.2)
    pytest.fail(f"timed out waiting for {what}")


def finish(proc: subprocess.Popen, seconds: float = 900) -> str:
    _, stderr = proc.communicate(timeout=seconds)
    assert proc.returncode == 0, f"the study failed:\n{stderr}"
    return stderr


def assert_same_results(out: Path, local: Path):
    for run in RUNS:
        ours = (out / "runs" / run / "eval.json").read_text()
        theirs = (local / "runs" / run / "eval.json").read_text()
        assert json.loads(ours) == json.loads(theirs), f"{run}: the cluster's evaluation differs from the local one"
    for name in ["reference/random.json", "reference/planner.json", "gym/ppo-cma-s0.json", "gym/ppo-s1.json"]:
        assert json.loads((out / name).read_text()) == json.loads((local / name).read_text()), name
    report = (out / "report.md").read_text()
    assert all(run in report for run in RUNS), report[:2000]
    assert (out / "fig5-reward.png").stat().st_size > 1000


def checkpointed_run_on(out: Path, node_id: str):
    """A run in flight on `node_id` that has written a checkpoint."""
    for name, task in status(out).items():
        if (
            task["kind"] == "run"
            and task["state"] == "running"
            and task["nodes"][-1:] == [node_id]
            and (out / "runs" / name / "checkpoint" / "meta.ron").exists()
            and not (out / "runs" / name / "eval.json").exists()
        ):
            return name
    return None


def test_a_node_lost_mid_run_is_retried_elsewhere_and_resumes(agvuav_bin, cluster, local_study, tmp_path):
    second = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    out = tmp_path / "study"
    start = time.monotonic()
    proc = driver(agvuav_bin, cluster.address, out)
    victim = wait_for("a checkpointed run on the second node", lambda: checkpointed_run_on(out, second.node_id), proc)
    cluster.remove_node(second, allow_graceful=False)
    stderr = finish(proc)
    print(f"\ncluster study (a node lost): {time.monotonic() - start:.1f} s", file=sys.stderr)
    task = status(out)[victim]
    assert task["state"] == "done", stderr
    assert len(task["nodes"]) >= 2 and task["nodes"][0] == second.node_id != task["nodes"][-1], task
    # Resumed, not started over: a second invocation's Rerun segment beside the first.
    assert (out / "runs" / victim / "train-1.rrd").exists(), sorted(os.listdir(out / "runs" / victim))
    assert_same_results(out, local_study)


def test_a_killed_driver_reruns_without_redoing_finished_runs(agvuav_bin, cluster, local_study, tmp_path):
    out = tmp_path / "study"
    proc = driver(agvuav_bin, cluster.address, out)

    def one_done_one_checkpointed():
        done = [r for r in RUNS if (out / "runs" / r / "eval.json").exists()]
        going = [
            r for r in RUNS
            if r not in done and (out / "runs" / r / "checkpoint" / "meta.ron").exists()
        ]  # fmt: skip
        return (done, going) if done and going else None

    done, going = wait_for("a finished run and a checkpointed one", one_done_one_checkpointed, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = {r: (out / "runs" / r / "eval.json").read_bytes() for r in done}
    # The killed driver's tasks go with it: nothing holds the run folders for long.
    lock = out / "runs" / going[0] / "writer.lock"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and _locked(lock):
        time.sleep(0.2)
    assert not _locked(lock), f"a run of the killed driver still writes to {lock.parent}"
    stderr = finish(driver(agvuav_bin, cluster.address, out))
    assert "already finished, skipped" in stderr, stderr
    for run, text in kept.items():
        assert (out / "runs" / run / "eval.json").read_bytes() == text, f"{run} was run again"
        assert not (out / "runs" / run / "train-1.rrd").exists(), f"{run} was trained again"
    assert_same_results(out, local_study)


def test_a_folder_other_nodes_cannot_see_is_refused(agvuav_bin, cluster, tmp_path, monkeypatch):
    """The probe: a task on a node without the study folder fails with a clear error, and
    the study stops rather than writing runs where the driver will not find them."""
    out = tmp_path / "study"
    proc = driver(agvuav_bin, cluster.address, out)
    # The probe file vanishes under the tasks' feet, as on a node with its own disk.
    wait_for("the probe", lambda: (out / ".ray-probe").exists(), proc, seconds=120)
    (out / ".ray-probe").write_text("another disk")
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 1, stderr
    assert "cannot see the study folder" in stderr and "storage every node sees" in stderr, stderr


def _locked(path: Path) -> bool:
    import fcntl

    with open(path, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False

