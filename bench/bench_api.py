"""API latency: p50/p95 of GET /api/jobs with 1,000 jobs in the DB while a worker is busy.

Baseline in the same run: GET /api/health (one DB round trip), so the ratio shows what listing
costs beyond the HTTP + session overhead. Real HTTP over loopback, real SQLite file.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import uvicorn

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from app.main import create_app  # noqa: E402
from control.db import upgrade_to_head  # noqa: E402
from control.settings import Settings  # noqa: E402


def percentile(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


def timed_gets(client: httpx.Client, url: str, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        r = client.get(url)
        out.append((time.perf_counter() - t0) * 1e3)
        r.raise_for_status()
    return out


def main() -> None:
    data_dir = Path(tempfile.mkdtemp(prefix="clab-bench-"))
    settings = Settings(data_dir=data_dir)
    upgrade_to_head(settings.db_url)
    app = create_app(settings)
    queue = app.state.queue
    for _ in range(999):
        queue.enqueue("noop", {"seconds": 0})
    busy = queue.enqueue("noop", {"seconds": 600, "steps": 6000})
    # only the busy job should run: mark the rest finished directly through the queue API
    for job in queue.list(state="queued", limit=1000):
        if job.id != busy.id:
            queue.cancel(job.id)

    env = dict(os.environ, CLAB_DATA_DIR=str(data_dir), PYTHONPATH=str(REPO))
    worker = subprocess.Popen(
        [sys.executable, "-m", "worker", "run"], cwd=REPO, env=env, stderr=subprocess.DEVNULL
    )
    while queue.get(busy.id).state != "running":
        time.sleep(0.1)

    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=0, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    port = server.servers[0].sockets[0].getsockname()[1]
    base = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client() as client:
            timed_gets(client, f"{base}/api/jobs", 20)  # warm-up
            health = timed_gets(client, f"{base}/api/health", 200)
            jobs50 = timed_gets(client, f"{base}/api/jobs?limit=50", 200)
            jobs1000 = timed_gets(client, f"{base}/api/jobs?limit=1000", 50)
        assert queue.count() == 1000 and queue.get(busy.id).state == "running"
        print(f"jobs in DB: {queue.count()}, worker busy on job {busy.id}")
        for name, xs in (
            ("GET /api/health (baseline)", health),
            ("GET /api/jobs?limit=50", jobs50),
            ("GET /api/jobs?limit=1000", jobs1000),
        ):
            p50, p95 = statistics.median(xs), percentile(xs, 0.95)
            print(f"{name:32s} p50 {p50:7.2f} ms   p95 {p95:7.2f} ms")
        ratio = statistics.median(jobs50) / statistics.median(health)
        print(f"ratio p50 jobs?limit=50 / health: {ratio:.2f}x")
    finally:
        server.should_exit = True
        worker.terminate()
        worker.wait(timeout=30)


if __name__ == "__main__":
    main()
