"""Worker processes against a real DB file: concurrency, SIGKILL recovery, SIGTERM, cancel."""

from __future__ import annotations

import os
import signal
from collections import Counter

from tests.conftest import wait_until


def test_two_workers_drain_100_jobs_none_twice(queue, workers):
    ids = [queue.enqueue("noop", {"seconds": 0.0, "steps": 1}).id for _ in range(100)]
    a = workers.start("--exit-when-idle", "--worker-id", "A")
    b = workers.start("--exit-when-idle", "--worker-id", "B")
    assert a.wait(timeout=120) == 0 and b.wait(timeout=120) == 0
    jobs = [queue.get(i) for i in ids]
    assert all(j.state == "succeeded" for j in jobs), Counter(j.state for j in jobs)
    assert all(j.attempts == 1 for j in jobs)  # a second claim would have counted an attempt
    by_worker = Counter(j.last_worker for j in jobs)
    assert set(by_worker) <= {"A", "B"} and sum(by_worker.values()) == 100


def test_sigkilled_worker_job_is_retried_after_lease_and_completes_once(queue, workers):
    job = queue.enqueue("noop", {"seconds": 3.0, "steps": 30})
    victim = workers.start("--worker-id", "victim")
    wait_until(lambda: queue.get(job.id).progress > 0.1, timeout=300, what="job to start")
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=10)
    assert queue.get(job.id).state == "running"  # nobody told the DB: the lease must expire
    workers.start("--worker-id", "rescuer")
    final = wait_until(
        lambda: (j := queue.get(job.id)).state in ("succeeded", "failed") and j,
        timeout=60,
        what="retry to finish",
    )
    assert final.state == "succeeded"
    assert final.attempts == 2 and final.last_worker == "rescuer"


def test_sigterm_releases_the_running_job(queue, workers):
    job = queue.enqueue("noop", {"seconds": 30.0, "steps": 300})
    proc = workers.start("--worker-id", "graceful")
    wait_until(lambda: queue.get(job.id).state == "running", timeout=300, what="job to start")
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=20) == 0
    released = queue.get(job.id)
    assert released.state == "queued" and released.attempts == 0
    assert "released" in released.message


def test_cancel_stops_a_running_job(queue, workers):
    job = queue.enqueue("noop", {"seconds": 60.0, "steps": 600})
    workers.start()
    wait_until(lambda: queue.get(job.id).state == "running", timeout=300, what="job to start")
    queue.cancel(job.id)
    final = wait_until(
        lambda: (j := queue.get(job.id)).state != "running" and j, timeout=20, what="cancel"
    )
    assert final.state == "cancelled" and final.progress < 0.5


def test_failing_handler_marks_job_failed_with_traceback(queue, workers):
    job = queue.enqueue("noop", {"seconds": 0.0, "steps": 1, "fail": True})
    workers.start("--exit-when-idle").wait(timeout=60)
    final = queue.get(job.id)
    assert final.state == "failed" and "noop asked to fail" in final.error


def test_selftest_reports_versions_of_the_heavy_stack(queue, workers):
    job = queue.enqueue("selftest", {})
    workers.start("--exit-when-idle").wait(timeout=180)
    final = queue.get(job.id)
    assert final.state == "succeeded", final.error
    versions = final.result["versions"]
    for name in ("torch", "pinocchio", "pybullet_api", "viser", "numpy"):
        assert versions[name], name
    assert final.result["checks"]["torch_matmul"] == [[2.0, 3.0], [6.0, 11.0]]
    assert final.result["checks"]["iiwa_joints"] == 7


def test_serve_stops_its_workers_on_sigterm_and_orphans_exit(data_dir):
    import subprocess
    import sys
    import time

    import httpx

    from tests.conftest import REPO, free_port, worker_env

    port = free_port()
    env = worker_env(data_dir, CLAB_PORT=str(port))
    serve = subprocess.Popen(
        [sys.executable, "-m", "app", "serve", "--workers", "2"], cwd=REPO, env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip

    def up():
        try:
            return httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1).status_code == 200
        except httpx.HTTPError:
            return False

    wait_until(up, timeout=300, what="app to serve")
    out = subprocess.run(["pgrep", "-P", str(serve.pid)], capture_output=True, text=True)
    children = [int(p) for p in out.stdout.split()]
    assert len(children) == 4  # 2 batch workers and the 2 default session slots
    serve.send_signal(signal.SIGTERM)
    assert serve.wait(timeout=60) == 0

    def gone(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().split()[2] == "Z"  # a zombie has exited
        except FileNotFoundError:
            return True

    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(gone(p) for p in children):
        time.sleep(0.2)
    assert all(gone(p) for p in children), "workers outlived `app serve`"


def pid_gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] == "Z"  # a zombie has exited
    except FileNotFoundError:
        return True


def test_worker_exits_and_releases_its_job_when_its_parent_dies(settings, queue, data_dir):
    """A real parent starts the worker and is SIGKILLed while the worker runs a job."""
    import subprocess
    import sys

    from tests.conftest import REPO, worker_env

    job = queue.enqueue("noop", {"seconds": 60.0, "steps": 600})
    spawn = (
        "import os, subprocess, sys, time\n"
        "p = subprocess.Popen([sys.executable, '-m', 'worker', 'run', '--parent-pid', "
        "str(os.getpid())])\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(600)\n"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", spawn], cwd=REPO, env=worker_env(data_dir),
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    worker_pid = int(parent.stdout.readline())
    try:
        wait_until(lambda: queue.get(job.id).state == "running", timeout=300, what="job to run")
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        wait_until(lambda: pid_gone(worker_pid), timeout=30, what="orphaned worker to exit")
        released = queue.get(job.id)
        assert released.state == "queued" and "released" in released.message
    finally:
        if not pid_gone(worker_pid):
            os.kill(worker_pid, signal.SIGKILL)


def test_serve_restarts_a_killed_worker_and_the_job_completes(data_dir, queue):
    """SIGKILL the worker under `app serve`: the supervisor starts another, which takes the
    job up again once its lease expires; nobody intervenes."""
    import subprocess
    import sys

    import httpx

    from tests.conftest import REPO, free_port, worker_env

    port = free_port()
    env = worker_env(data_dir, CLAB_PORT=str(port))
    log_path = data_dir / "serve.log"
    serve = subprocess.Popen(
        [sys.executable, "-m", "app", "serve", "--workers", "1", "--session-slots", "0"],
        cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=log_path.open("w"),
    )  # fmt: skip

    def up() -> bool:
        try:
            return httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1).status_code == 200
        except httpx.HTTPError:
            return False

    def children() -> list[int]:
        out = subprocess.run(["pgrep", "-P", str(serve.pid)], capture_output=True, text=True)
        return [int(p) for p in out.stdout.split() if not pid_gone(int(p))]

    try:
        url = f"http://127.0.0.1:{port}/api/jobs"
        wait_until(up, timeout=300, what="app to serve")
        wait_until(lambda: len(children()) == 1, timeout=300, what="the worker to start")
        job = httpx.post(url, json={"kind": "noop", "params": {"seconds": 4, "steps": 40}})
        job_id = job.json()["id"]
        wait_until(lambda: queue.get(job_id).progress > 0.1, timeout=300, what="job to run")
        (victim,) = children()
        os.kill(victim, signal.SIGKILL)
        wait_until(lambda: (c := children()) and c[0] != victim, timeout=300, what="a new worker")
        final = wait_until(
            lambda: (j := queue.get(job_id)).state in ("succeeded", "failed") and j,
            timeout=90,
            what="the job to finish",
        )
        assert final.state == "succeeded" and final.attempts == 2, final.error
    finally:
        serve.send_signal(signal.SIGTERM)
        serve.wait(timeout=60)
    log = log_path.read_text()
    assert f"pid {victim}) exited with code -9" in log and "restarted as pid" in log, log
