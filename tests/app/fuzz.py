"""`make fuzz`: schemathesis against `python -m app serve` on a seeded temporary DB.

Every check schemathesis has, over every operation of the OpenAPI document, within a time
budget; the run fails on any server error or schema violation. Budget and seed are printed
(and can be set: FUZZ_SECONDS, FUZZ_SEED, FUZZ_EXAMPLES) so a failure can be replayed.

The DB is SQLite in the temporary data dir, or, under `python -m tests.pg run --` (which sets
CLAB_TEST_DATABASE_URL: `make fuzz-postgres`), a fresh database on that PostgreSQL server,
dropped afterwards. A CLAB_DATABASE_URL in the environment is ignored: the fuzz writes rows.

One check is left out: `positive_data_acceptance` takes every request that matches the JSON
Schema for one the server must accept, but a job's params are also checked against the DB
(an id must name a row: 422 naming the field) and against rules JSON Schema cannot state
(exactly one of policy_id/baseline, a training config's relations between fields).
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx

from tests.conftest import REPO, free_port


def seed_rows(data_dir: Path, database_url: str | None = None) -> None:
    """A dataset with episodes, a policy, an evaluation run with trials and a finished job,
    so that generated ids find rows as well as missing ones."""
    from control.db import make_engine, make_session_factory, session_scope, upgrade_to_head
    from control.models import Dataset, Episode, EvalRun, EvalTrial, Job, Policy
    from control.settings import Settings
    from control.world import WORLDS

    settings = Settings(data_dir=data_dir, database_url=database_url)
    upgrade_to_head(settings.db_url)
    engine = make_engine(settings.db_url)
    world = WORLDS["tight-9N"].model_dump(mode="json")
    with session_scope(make_session_factory(engine)) as s:
        ds = Dataset(
            name="fuzz", kind="scripted", store_path="datasets/fuzz/store.zarr", world=world
        )
        s.add(ds)
        s.flush()
        s.add_all(Episode(dataset_id=ds.id, index=i, length=10, seed=i) for i in range(3))
        policy = Policy(name="p", preset="smoke", config={}, dataset_id=ds.id, world=world)
        s.add(policy)
        s.flush()
        run = EvalRun(policy_id=policy.id, n_trials=2, seed=0, params={}, summary={}, world=world)
        s.add(run)
        s.flush()
        s.add_all(
            EvalTrial(run_id=run.id, index=i, seed=i, outcome="I", box_pose=[], metrics={})
            for i in range(2)
        )
        s.add(Job(kind="noop", params={}, state="failed", error="Traceback\nValueError: x"))
    engine.dispose()


@contextmanager
def fuzz_database() -> Iterator[str | None]:
    """A fresh database on the server CLAB_TEST_DATABASE_URL names (tests/pg.py), else None
    (SQLite in the data dir)."""
    from tests.pg import TEST_DB_ENV, fresh_database

    if os.environ.get(TEST_DB_ENV):
        with fresh_database(os.environ[TEST_DB_ENV]) as url:
            yield url
    else:
        yield None


def main() -> int:
    budget = int(os.environ.get("FUZZ_SECONDS", "300"))
    seed = int(os.environ.get("FUZZ_SEED", str(random.randrange(2**31))))
    examples = int(os.environ.get("FUZZ_EXAMPLES", "200"))
    with tempfile.TemporaryDirectory(prefix="clab-fuzz-") as tmp, fuzz_database() as db_url:
        data_dir = Path(tmp) / "var"
        data_dir.mkdir()
        seed_rows(data_dir, db_url)
        port = free_port()
        env = {**os.environ, "CLAB_DATA_DIR": str(data_dir), "CLAB_PORT": str(port)}
        env.pop("CLAB_DATABASE_URL", None)
        if db_url:
            env["CLAB_DATABASE_URL"] = db_url
        log_path = Path(tmp) / "serve.log"
        with log_path.open("w") as log:
            server = subprocess.Popen(
                [sys.executable, "-m", "app", "serve", "--workers", "0"],
                cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=log,
            )  # fmt: skip
        try:
            url = f"http://127.0.0.1:{port}"
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                try:
                    if httpx.get(f"{url}/api/health", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.2)
            report = Path(tmp) / "report"
            db = "SQLite" if not db_url else db_url.split("://")[0]
            print(f"fuzz: budget {budget} s, seed {seed}, up to {examples} examples/operation, "
                  f"DB {db}")  # fmt: skip
            cmd = [
                str(Path(sys.executable).parent / "schemathesis"), "run", f"{url}/openapi.json",
                "--checks", "all", "--exclude-checks", "positive_data_acceptance",
                "--seed", str(seed), "--max-time", str(budget),
                "--max-examples", str(examples), "--workers", "1",
                "--report", "ndjson", "--report-dir", str(report),
                "--request-timeout", "30",
            ]  # fmt: skip
            code = subprocess.run(cmd, cwd=tmp).returncode
            print(summarize(report))
            errors = [
                line for line in log_path.read_text().splitlines()
                if "Traceback" in line or "Exception in ASGI" in line
            ]  # fmt: skip
            if errors:
                print(f"fuzz: {len(errors)} server tracebacks in the app log; their errors:")
                for line, n in last_lines(log_path.read_text()).most_common(10):
                    print(f"  {n} x {line}")
                code = code or 1
        finally:
            server.terminate()
            server.wait(timeout=30)
    print(f"fuzz: exit {code} (budget {budget} s, seed {seed}; replay with FUZZ_SEED={seed})")
    return code


def last_lines(log: str) -> Counter[str]:
    """The exception line ending each traceback in the app log (the log is gone after the
    run: this is what names the failing code)."""
    counts: Counter[str] = Counter()
    in_tb = False
    for line in log.splitlines():
        if line.startswith("Traceback"):
            in_tb = True
        elif in_tb and line and not line.startswith((" ", "\t", "The above", "During")):
            counts[line[:200]] += 1
            in_tb = False
    return counts


def status_codes(event: object) -> list[int]:
    """Every response status in one ndjson event (they nest interactions at varying depths)."""
    if isinstance(event, dict):
        own = [event["status_code"]] if isinstance(event.get("status_code"), int) else []
        return own + [c for k, v in event.items() if k != "status_code" for c in status_codes(v)]
    if isinstance(event, list):
        return [c for v in event for c in status_codes(v)]
    return []


def summarize(report: Path) -> str:
    """Response and status counts from schemathesis' ndjson event stream."""
    counts: Counter[int] = Counter()
    for path in report.glob("*.ndjson"):
        for line in path.read_text().splitlines():
            counts.update(status_codes(json.loads(line)))
    by_code = ", ".join(f"{k}: {v}" for k, v in sorted(counts.items()))
    errors = sum(v for k, v in counts.items() if k >= 500)
    return f"fuzz: {sum(counts.values())} responses ({by_code}); 5xx: {errors}"


if __name__ == "__main__":
    sys.exit(main())
