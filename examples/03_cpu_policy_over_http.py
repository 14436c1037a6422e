"""Example 03: the `cpu` policy of docs/results.md end to end through the running app's API.

Generate 120 scripted demonstrations in the firm-16N world, take the first 100 successful ones
as a subset, train the `cpu` preset (about an hour on two busy cores), evaluate it over 100
seeded trials in its training world and analyse the curvature. Start the app first
(`make run`), then:

    .venv/bin/python examples/03_cpu_policy_over_http.py [http://127.0.0.1:8000]
"""

import json
import sys
import time

import httpx

URL = sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8000"


def job(kind: str, params: dict) -> dict:
    """Queue one job and wait for it; exits on failure with its last error line."""
    r = httpx.post(f"{URL}/api/jobs", json={"kind": kind, "params": params}, timeout=30)
    r.raise_for_status()
    jid = r.json()["id"]
    print(time.strftime("%H:%M:%S"), "queued", kind, jid, flush=True)
    while True:
        j = httpx.get(f"{URL}/api/jobs/{jid}", timeout=30).json()
        if j["state"] not in ("queued", "running"):
            print(time.strftime("%H:%M:%S"), kind, j["state"], flush=True)
            if j["state"] != "succeeded":
                sys.exit((j["error"] or "").strip().splitlines()[-1:])
            return j["result"]
        time.sleep(10)


def main() -> None:
    gen = job("generate_demos", {"name": "src16", "n_episodes": 120, "seed": 300,
                                 "world": "firm-16N"})  # fmt: skip
    r = httpx.post(
        f"{URL}/api/datasets/{gen['dataset_id']}/subset",
        json={"name": "src16-ok-first100", "n": 100, "mode": "first"},
        timeout=30,
    )
    r.raise_for_status()
    policy = job("train_policy", {"dataset_id": r.json()["id"], "preset": "cpu", "name": "cpu16"})
    run = job("evaluate", {"policy_id": policy["policy_id"], "n_trials": 100, "seed": 0})
    job("analyze_run", {"run_id": run["run_id"]})
    summary = httpx.get(f"{URL}/api/evals/{run['run_id']}", timeout=30).json()["summary"]
    print(json.dumps({k: summary[k] for k in ("counts", "binary_success_rate")}))


if __name__ == "__main__":
    main()
