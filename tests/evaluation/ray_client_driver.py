"""`python -m tests.evaluation.ray_client_driver OUT TEMP`: the `ray://` client check in a fresh
process (run by test_ray_client.py).

A Cluster head with a client server on a free loopback port, the scripted-baseline evaluation
through `ray://127.0.0.1:<port>` and through the local pool, the trials written under OUT and a
JSON summary on the last stdout line. A fresh process because Ray Client keeps per-process
global state (the client hook, the connected context) that a pytest process which already ran
`ray.init` drivers does not give back; Ray's own logs go under TEMP so the test can show them.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

# a single-machine head bound to loopback: without this the client server's per-client driver
# looks for the GCS at the machine's routable IP, where nothing listens
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"

import ray  # noqa: E402
from ray.cluster_utils import Cluster  # noqa: E402

from tests.conftest import free_port  # noqa: E402
from worker.evaluation.evaluate import evaluate  # noqa: E402
from worker.evaluation.policies import policy_factory  # noqa: E402
from worker.evaluation.ray_trials import ray_trial_runner  # noqa: E402
from worker.evaluation.rollout import RolloutConfig  # noqa: E402

N_TRIALS, SEED = 3, 11
CONFIG = RolloutConfig(time_limit=20.0)  # long enough for the demonstrator to finish


def _summary(result) -> dict:  # noqa: ANN001 - worker.evaluation.evaluate's result
    return {
        "status": result.status,
        "n_done": result.n_done,
        "outcomes": [t["outcome"] for t in result.trials],
        "counts": result.outcomes["counts"],
        "error_table": result.error_table,
        "restarts": result.restarts,
    }


def main(out: Path, temp: Path) -> dict:
    port = free_port()
    cluster = Cluster(
        initialize_head=True,
        head_node_args={
            "num_cpus": 2,
            "node_ip_address": "127.0.0.1",
            "ray_client_server_port": port,
            "include_dashboard": False,
            "temp_dir": str(temp),
        },
    )
    try:
        address = f"ray://127.0.0.1:{port}"
        pool = evaluate(policy_factory("scripted"), N_TRIALS, SEED, 2, out / "pool", config=CONFIG)
        on_ray = evaluate(policy_factory("scripted"), N_TRIALS, SEED, 2, out / "ray",
                          config=CONFIG, runner=ray_trial_runner(address))  # fmt: skip
        return {
            "address": address,
            "connected": ray.util.client.ray.is_connected(),
            "pool": _summary(pool),
            "ray": _summary(on_ray),
        }
    finally:
        ray.shutdown()
        cluster.shutdown()


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1]), Path(sys.argv[2]))))
