"""The connection to a Ray cluster (CLAB_RAY_ADDRESS), made once per process on first use.

Only the Ray execution modules import this, and the job handlers import those only when
`Settings.ray_address` is set: without it no process imports ray (docs/SCALE.md).

Every Ray process, the head and the workers alike, must see the data dir at the same path
(a shared filesystem): a task writes its artifacts there and the head's handler reads them.
"""

from __future__ import annotations

import logging
import time

import ray

LOCAL = "local"
CLIENT_PREFIX = "ray://"
CLIENT_ATTEMPTS = 3  # the head starts one server process per client; a start can fail
CLIENT_RETRY_S = 2.0

log = logging.getLogger(__name__)


def connect(address: str) -> None:
    """Join the cluster at `address` ('auto', 'ray://host:10001', 'host:6379'), or start an
    in-process one for 'local'. A process already connected (a test's `ray.init(num_cpus=2)`,
    an earlier job) keeps its connection."""
    if ray.is_initialized():
        return
    kwargs = {"include_dashboard": False, "log_to_driver": False}
    if address == LOCAL:
        ray.init(**kwargs)
    elif address.startswith(CLIENT_PREFIX):
        _connect_client(address, kwargs)
    else:
        ray.init(address=address, **kwargs)


def _connect_client(address: str, kwargs: dict) -> None:
    """Ray Client: the head's proxy starts a server process for each client, and that start
    fails now and then on a loaded head (the process dies at once, "Starting Ray client
    server failed"; 1 of 4 connections on this 2-core machine under load). The proxy frees
    the failed server, so a new connection gets a fresh one: retry a few times."""
    for attempt in range(1, CLIENT_ATTEMPTS + 1):
        try:
            ray.init(address=address, **kwargs)
            return
        except ConnectionAbortedError as err:
            ray.shutdown()  # drop the half-made client context before the next try
            if attempt == CLIENT_ATTEMPTS:
                raise ConnectionAbortedError(
                    f"{address}: the Ray client server failed to start {attempt} times; "
                    f"see ray_client_server_*.err in the head's session logs ({err})"
                ) from err
            log.warning("%s: client server start failed (attempt %d), retrying", address, attempt)
            time.sleep(CLIENT_RETRY_S)


def cluster_gpus() -> float:
    """GPUs the cluster has in total (0 on a CPU-only cluster)."""
    return float(ray.cluster_resources().get("GPU", 0.0))


def cancel_and_wait(refs: list, grace_s: float = 5.0) -> None:
    """Cancel tasks: queued ones never run, running ones get KeyboardInterrupt (so a trial
    stops at its next Python line and a training loop saves its checkpoint); whatever has not
    ended after `grace_s` is killed with its worker process."""
    if not refs:
        return
    for ref in reversed(refs):  # the queued (last submitted) first, before a CPU frees up
        ray.cancel(ref, force=False)
    _, left = ray.wait(refs, num_returns=len(refs), timeout=grace_s)
    for ref in left:
        ray.cancel(ref, force=True)
    if left:
        ray.wait(left, num_returns=len(left), timeout=grace_s)
