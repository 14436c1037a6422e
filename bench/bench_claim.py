"""Queue claim throughput: 4 worker processes draining the same queue on SQLite and PostgreSQL.

Each process runs the real `JobQueue.claim` loop (reap expired leases, block dead dependants,
claim: SQLite's conditional UPDATE, PostgreSQL's FOR UPDATE SKIP LOCKED) and marks each job
succeeded, as a worker does around a job that does nothing; the figure is jobs claimed and
finished per second from the common start to the last process's end. Baseline in the same run:
SQLite, the embedded default (WAL, synchronous=NORMAL, a file in a temporary directory).
PostgreSQL is a throwaway server (tests/pg.py) with fsync on and synchronous_commit off, the
durability SQLite's WAL + NORMAL gives (a crash may lose the last commits, never consistency).
Every run also checks that each job was claimed exactly once.

    .venv/bin/python bench/bench_claim.py          # CLAB_BENCH_JOBS (default 1000)
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from control.db import upgrade_to_head  # noqa: E402
from tests.pg import claim_race, enqueue_noops, fresh_database, running_server  # noqa: E402

WORKERS = 4
PG_SETTINGS = {"fsync": "on", "full_page_writes": "on", "synchronous_commit": "off"}


def drain(url: str, n_jobs: int) -> float:
    """Jobs per second for WORKERS processes over `n_jobs` fresh jobs at `url`."""
    upgrade_to_head(url)
    ids = enqueue_noops(url, n_jobs)
    claimed, elapsed = claim_race(url, WORKERS)
    everything = sorted(i for mine in claimed.values() for i in mine)
    if everything != sorted(ids):
        raise AssertionError(f"{url}: {len(everything)} claims for {len(ids)} jobs")
    per_worker = ", ".join(str(len(m)) for m in claimed.values())
    print(f"  {len(ids)} jobs in {elapsed:.2f} s, each once (per worker: {per_worker})")
    return n_jobs / elapsed


def main() -> None:
    n_jobs = int(os.environ.get("CLAB_BENCH_JOBS", "1000"))
    with tempfile.TemporaryDirectory() as tmp:
        print(f"SQLite, {WORKERS} workers:")
        sqlite = drain(f"sqlite:///{Path(tmp) / 'bench.db'}", n_jobs)
    with running_server(PG_SETTINGS) as server, fresh_database(server.url()) as url:
        print(f"PostgreSQL ({server.bin_dir.parent.name}), {WORKERS} workers:")
        postgres = drain(url, n_jobs)
    print(f"claim+finish throughput, {WORKERS} workers, {n_jobs} jobs:")
    print(f"  SQLite      {sqlite:8.1f} jobs/s  (baseline)")
    print(f"  PostgreSQL  {postgres:8.1f} jobs/s")
    print(f"  ratio PostgreSQL / SQLite: {postgres / sqlite:.2f}")


if __name__ == "__main__":
    main()
