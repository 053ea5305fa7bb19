"""``agvuav experiment`` on a Ray cluster: every task of the study is one Ray task.

    python -m agvuav.experiment --ray ADDRESS [--cpus-per-run N] [--max-retries N] EXPERIMENT_ARGS…

(``agvuav experiment --ray ADDRESS …`` runs this.) ``EXPERIMENT_ARGS`` are
``agvuav experiment``'s own (``--scene``, ``--models``, ``--seeds``, ``--out``, …). The driver

1. asks the CLI for the study's tasks (``agvuav experiment … --plan-json``): one a training
   run, plus the reference rows and the Pendulum curves;
2. takes the study folder's lock (``writer.lock``, the one a local study takes), so one
   writer owns the study, and leaves a probe file in it;
3. submits every unfinished task as a Ray task asking for the CPUs its config names
   (``cpus``; else ``--cpus-per-run``); the task runs ``agvuav experiment … --run NAME``
   on its node, in the driver's working folder, with the same binary path;
4. prints progress (queued, running where, done with the completion rate) and keeps it in
   ``<out>/ray-status.json``;
5. when every task has finished, runs the local ``agvuav experiment …`` with the same
   arguments, which finds every run finished and writes the report and figures as a local
   study does.

Where the runs live: **a study folder every node sees** (shared storage: NFS, a cluster
file system), as does the working folder with the scene, configs and demos, and the binary
at the same path. A node that cannot see the probe file refuses its task with a clear
error, and the study stops, so no run is written where the driver will not find it.

Faults: a node lost mid-run kills its task; Ray runs the task again elsewhere (up to
``--max-retries`` times) and the run resumes from its last checkpoint (exact resume: the
study's results are those of an uninterrupted one). A killed driver takes its tasks down
with it; the same command again skips the finished runs and resumes the others. A task
that fails for a reason of its own (the CLI exits non-zero: a bad config, a damaged demo)
is reported and not retried.
"""

from __future__ import annotations

import argparse
import ctypes
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

PROBE = ".ray-probe"
STATUS = "ray-status.json"
LOCK = "writer.lock"


class StudyError(RuntimeError):
    """A task failed for a reason of its own: reported, never retried."""


def main(argv: list[str] | None = None) -> int:
    args, study_args = _parse(sys.argv[1:] if argv is None else argv)
    try:
        import ray
    except ImportError:
        print(
            "error: --ray needs Ray: pip install './python[ray]' (or pip install ray)",
            file=sys.stderr,
        )
        return 2
    binary = _binary(args.bin)
    plan = _plan(binary, study_args)
    out = Path(plan["out"])
    out.mkdir(parents=True, exist_ok=True)
    lock = _take_study_lock(out)
    token = uuid.uuid4().hex
    (out / PROBE).write_text(token)
    ray.init(address=args.ray, log_to_driver=False)
    try:
        failures = _run_tasks(ray, binary, study_args, plan, token, args)
    finally:
        ray.shutdown()
    if failures:
        for name, message in failures.items():
            print(f"error: task {name}: {message}", file=sys.stderr)
        print(
            f"error: {len(failures)} task(s) failed; the finished runs stay in {out}; "
            "fix the cause and run the same command again",
            file=sys.stderr,
        )
        return 1
    # The report: the local study finds every run finished. It takes the lock itself.
    lock.close()
    return subprocess.run([binary, "experiment", *study_args]).returncode


def _parse(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    parser = argparse.ArgumentParser(
        prog="python -m agvuav.experiment",
        description="agvuav experiment on a Ray cluster; other arguments go to agvuav experiment",
    )
    parser.add_argument("--ray", required=True, metavar="ADDRESS", help="the cluster (ray.init address)")
    parser.add_argument("--cpus-per-run", type=int, default=1, help="CPUs a run asks for where its config names none")
    parser.add_argument("--max-retries", type=int, default=3, help="reruns of a task whose node or worker died")
    parser.add_argument("--bin", help="the agvuav binary (default: $AGVUAV_BIN, else agvuav on PATH)")
    args, rest = parser.parse_known_args(argv)
    if args.cpus_per_run < 1:
        parser.error("--cpus-per-run must be at least 1")
    return args, rest


def _binary(given: str | None) -> str:
    path = given or os.environ.get("AGVUAV_BIN") or shutil.which("agvuav")
    if not path or not Path(path).is_file():
        sys.exit("error: no agvuav binary: pass --bin, set AGVUAV_BIN, or put agvuav on PATH")
    return str(Path(path).resolve())


def _plan(binary: str, study_args: list[str]) -> dict:
    done = subprocess.run(
        [binary, "experiment", *study_args, "--plan-json"], capture_output=True, text=True
    )
    if done.returncode != 0:
        sys.exit(done.stderr.strip() or f"error: agvuav experiment --plan-json exited {done.returncode}")
    return json.loads(done.stdout)


def _take_study_lock(out: Path):
    handle = open(out / LOCK, "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        sys.exit(f"error: {out} is in use: {holder} is writing to it; wait for it to end (or stop it)")
    handle.seek(0)
    handle.truncate()
    handle.write(f"pid {os.getpid()} (python -m agvuav.experiment --ray, since {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())})\n")
    handle.flush()
    return handle


def _run_tasks(ray, binary, study_args, plan, token, args) -> dict[str, str]:
    """Submits the unfinished tasks and waits for them; returns the failures."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    here = ray.get_runtime_context().get_node_id()
    board = ray.remote(num_cpus=0)(Board).options(
        scheduling_strategy=NodeAffinitySchedulingStrategy(node_id=here, soft=False)
    ).remote()
    task = ray.remote(max_retries=args.max_retries, retry_exceptions=False)(run_task)
    tasks = {t["name"]: t for t in plan["tasks"]}
    finished = [n for n, t in tasks.items() if t["finished"]]
    if finished:
        print(f"ray study: {len(finished)} of {len(tasks)} tasks already finished, skipped", file=sys.stderr)
    pending = {}
    for name, t in tasks.items():
        if t["finished"]:
            continue
        cpus = t["cpus"] or args.cpus_per_run
        ref = task.options(num_cpus=cpus).remote(
            binary, os.getcwd(), study_args, name, cpus, plan["out"], token, board
        )
        pending[ref] = name
    status = Status(Path(plan["out"]), tasks, finished)
    failures: dict[str, str] = {}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=2.0)
        for ref in ready:
            name = pending.pop(ref)
            try:
                ray.get(ref)
                status.done(name)
            except ray.exceptions.RayTaskError as e:
                failures[name] = _task_message(e)
                status.failed(name, failures[name])
            except ray.exceptions.RayError as e:
                failures[name] = f"{type(e).__name__}: {e}"
                status.failed(name, failures[name])
            if isinstance(failures.get(name), str) and "cannot see the study folder" in failures[name]:
                # Storage the nodes do not share: stop before more runs go astray.
                for other in list(pending):
                    ray.cancel(other, force=True)
                    failures.setdefault(pending.pop(other), "cancelled: the study stopped")
        try:
            status.update(ray.get(board.snapshot.remote(), timeout=10))
        except ray.exceptions.RayError:
            pass
        status.report()
    status.report(final=True)
    return failures


def _task_message(error) -> str:
    cause = getattr(error, "cause", None)
    return str(cause) if cause is not None else str(error)


class Board:
    """Where each task runs: tasks say so when they start (a Ray actor on the driver's node)."""

    def __init__(self):
        self.starts: dict[str, list[str]] = {}

    def started(self, name: str, node: str) -> None:
        self.starts.setdefault(name, []).append(node)

    def snapshot(self) -> dict[str, list[str]]:
        return self.starts


class Status:
    """The study's progress line and ``ray-status.json``."""

    def __init__(self, out: Path, tasks: dict, finished: list[str]):
        self.out, self.tasks = out, tasks
        self.state = {n: ("done" if n in finished else "queued") for n in tasks}
        self.starts: dict[str, list[str]] = {}
        self.errors: dict[str, str] = {}
        self.last_line, self.last_print = "", 0.0

    def update(self, starts: dict[str, list[str]]) -> None:
        self.starts = starts
        for name in starts:
            if self.state[name] == "queued":
                self.state[name] = "running"

    def done(self, name: str) -> None:
        self.state[name] = "done"

    def failed(self, name: str, message: str) -> None:
        self.state[name], self.errors[name] = "failed", message

    def _percent(self, name: str) -> float | None:
        total = self.tasks[name]["total_steps"]
        lines = _read_lines(self.out / "runs" / name / "progress.jsonl")
        if not total or not lines:
            return None
        try:
            return 100.0 * json.loads(lines[-1])["env_steps"] / total
        except (ValueError, KeyError):
            return None

    def _completion(self, name: str) -> float | None:
        try:
            return json.loads((self.out / "runs" / name / "eval.json").read_text())["completion_rate"]
        except (OSError, ValueError, KeyError):
            return None

    def snapshot(self) -> dict:
        runs = {}
        for name, state in self.state.items():
            entry = {"state": state, "kind": self.tasks[name]["kind"], "nodes": self.starts.get(name, [])}
            if state == "running":
                entry["percent"] = self._percent(name)
            if state == "done":
                entry["completion_rate"] = self._completion(name)
            if name in self.errors:
                entry["error"] = self.errors[name]
            runs[name] = entry
        return {"updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "tasks": runs}

    def report(self, final: bool = False) -> None:
        snap = self.snapshot()
        _write_json(self.out / STATUS, snap)
        tasks = snap["tasks"]
        count = {s: sum(1 for t in tasks.values() if t["state"] == s) for s in ("queued", "running", "done", "failed")}
        running = [
            f"{n} on {t['nodes'][-1][:8] if t['nodes'] else '?'}"
            + (f" ({t['percent']:.0f} %)" if t.get("percent") is not None else "")
            for n, t in tasks.items()
            if t["state"] == "running"
        ]
        line = (
            f"ray study: {count['done']}/{len(tasks)} done, {count['running']} running, "
            f"{count['queued']} queued, {count['failed']} failed"
            + (f"; running {', '.join(running)}" if running else "")
        )
        now = time.monotonic()
        if final or line != self.last_line or now - self.last_print > 60:
            print(line, file=sys.stderr, flush=True)
            self.last_line, self.last_print = line, now
        if final:
            for n, t in tasks.items():
                if t["state"] == "done" and t.get("completion_rate") is not None:
                    print(f"ray study: {n}: completion {t['completion_rate']:.3f}", file=sys.stderr)


def run_task(binary, cwd, study_args, name, cpus, out, token, board) -> None:
    """One task of the study on this node (a Ray task): ``agvuav experiment … --run NAME``."""
    import ray

    out = Path(out)
    node = ray.get_runtime_context().get_node_id()
    try:
        seen = (out / PROBE).read_text()
    except OSError:
        seen = None
    if seen != token:
        raise StudyError(
            f"node {node} cannot see the study folder {out} (the driver's probe file is "
            "missing or different there): put the study on storage every node sees"
        )
    if not Path(binary).is_file() or not Path(cwd).is_dir():
        raise StudyError(f"node {node} has no {binary} or {cwd}: the binary and the working folder must be at the same paths on every node")
    try:
        board.started.remote(name, node)
    except Exception:  # noqa: BLE001 - progress only
        pass
    if name not in ("references", "gym"):
        _wait_for_run_lock(out / "runs" / name)
    env = dict(os.environ, RAYON_NUM_THREADS=str(cpus))
    die_with_parent = _pdeathsig_setter()
    child = subprocess.Popen(
        [binary, "experiment", *study_args, "--run", name],
        cwd=cwd,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=die_with_parent,
    )
    try:
        _, stderr = child.communicate()
    except BaseException:
        # Cancelled (Ctrl-C at the driver): let the run write its checkpoint.
        child.send_signal(signal.SIGINT)
        try:
            child.wait(timeout=120)
        except subprocess.TimeoutExpired:
            child.kill()
        raise
    if child.returncode != 0:
        tail = "\n".join(stderr.strip().splitlines()[-5:])
        raise StudyError(f"exit {child.returncode} on node {node}: {tail}")


def _wait_for_run_lock(run_dir: Path, seconds: float = 120.0) -> None:
    """Waits until no process holds the run folder's lock: an earlier attempt's process on
    a lost node or a killed worker may take a moment to go."""
    lock = run_dir / LOCK
    deadline = time.monotonic() + seconds
    while lock.exists():
        with open(lock, "a+") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                fcntl.flock(handle, fcntl.LOCK_UN)
                return
            except BlockingIOError:
                handle.seek(0)
                holder = handle.read().strip()
        if time.monotonic() > deadline:
            raise StudyError(f"{run_dir} stays in use ({holder}) after {seconds:.0f} s")
        time.sleep(0.5)


def _pdeathsig_setter():
    """What the child runs before exec (Linux): the run dies with the Ray worker that started
    it, so a lost worker leaves no process writing to the run folder. The libc function is
    looked up here, in the parent: after fork the child only makes the one call."""
    try:
        prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    pr_set_pdeathsig, sigkill = 1, int(signal.SIGKILL)
    return lambda: prctl(pr_set_pdeathsig, sigkill)


def _read_lines(path: Path) -> list[str]:
    try:
        return path.read_text().splitlines()
    except OSError:
        return []


def _write_json(path: Path, value) -> None:
    partial = path.with_suffix(".json.partial")
    partial.write_text(json.dumps(value, indent=2))
    partial.replace(path)


if __name__ == "__main__":
    sys.exit(main())
