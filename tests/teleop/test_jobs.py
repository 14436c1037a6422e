"""The session and replay jobs in a real worker process: the URL in the progress message
serves viser, cancel stops the job, an idle session times out, and both free their port."""

from __future__ import annotations

import re
import socket

import httpx

from tests.conftest import wait_until
from tests.teleop.viser_client import ViserClient

PORTS = (18420, 18439)
ENV = {"CLAB_TELEOP_PORT_RANGE": f"[{PORTS[0]}, {PORTS[1]}]"}


def url_of(queue, job_id: int) -> str | None:
    m = re.search(r"viser (http://\S+)", queue.get(job_id).message or "")
    return m.group(1) if m else None


def port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def test_session_job_serves_viser_and_stops_on_cancel(queue, workers):
    workers.start(**ENV)
    job = queue.enqueue("teleop_session", {"cameras": False, "idle_timeout_s": 120})
    url = wait_until(lambda: url_of(queue, job.id), timeout=90, what="viser URL")
    port = int(url.rsplit(":", 1)[1].strip("/"))
    assert PORTS[0] <= port <= PORTS[1]
    assert "viser" in httpx.get(url, timeout=10).text.lower()
    client = ViserClient(url)
    wait_until(lambda: "| ok | unlocked" in queue.get(job.id).message, timeout=30,
               what="status line")  # fmt: skip
    client.close()
    queue.cancel(job.id)
    wait_until(lambda: queue.get(job.id).state == "cancelled", timeout=30, what="cancel")
    wait_until(lambda: port_free(port), timeout=10, what="port freed")


def test_idle_session_times_out_and_frees_port(queue, workers):
    workers.start(**ENV)
    job = queue.enqueue("teleop_session", {"cameras": False, "idle_timeout_s": 3})
    url = wait_until(lambda: url_of(queue, job.id), timeout=90, what="viser URL")
    port = int(url.rsplit(":", 1)[1].strip("/"))
    done = wait_until(lambda: queue.get(job.id).state == "succeeded" and queue.get(job.id),
                      timeout=60, what="idle timeout")  # fmt: skip
    assert done.result["stopped"] == "idle timeout"
    assert done.result["ticks"] > 100
    wait_until(lambda: port_free(port), timeout=10, what="port freed")
