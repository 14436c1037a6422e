"""docker-compose.yml cannot run here (no Docker engine); check it parses, that
`docker-compose config` (Debian's docker-compose) accepts it, and that it is consistent."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest
import yaml

from tests.conftest import REPO

TOKEN = "compose-test-token-0123456789"


def compose_config(*args: str, **env: str) -> dict:
    """The file as `docker-compose config` resolves it (profiles, anchors, variables)."""
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.fail("docker-compose is not installed (Debian package docker-compose)")
    out = subprocess.run(
        [exe, "-f", str(REPO / "docker-compose.yml"), *args, "config"],
        env={"PATH": os.environ["PATH"], "CLAB_API_TOKEN": TOKEN, **env},
        capture_output=True, text=True, timeout=600, cwd=REPO,  # a hang guard
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout)


def test_compose_has_app_worker_and_postgres_profile():
    spec = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    services = spec["services"]
    assert {"app", "worker", "postgres"} <= set(services)
    assert services["postgres"]["profiles"] == ["postgres"]
    assert services["app"]["command"][:3] == ["python", "-m", "app"]
    assert services["worker"]["command"][:3] == ["python", "-m", "worker"]
    for name in ("app", "worker"):
        env = services[name]["environment"]
        assert env["CLAB_DATA_DIR"] == "/data"
        assert "CLAB_API_TOKEN" in env  # the app binds 0.0.0.0 in a container: token required
    assert services["app"]["ports"][0].startswith("127.0.0.1:")


def test_image_copies_every_installed_package():
    """The Dockerfile copies each top-level package pyproject.toml installs (a package added
    to the project but not to the image would break the container at import)."""
    import tomllib

    include = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"
    ]["find"]["include"]
    copied = {
        line.split()[1] for line in (REPO / "Dockerfile").read_text().splitlines()
        if line.startswith("COPY ") and len(line.split()) == 3
    }  # fmt: skip
    assert {p.rstrip("*") for p in include} <= copied


def test_compose_config_validates_every_service_from_one_image():
    """All profiles on, the defaults of one machine. (`config` lists every service whatever
    the profiles; a profile only decides what `up` starts.)"""
    spec = compose_config("--profile", "postgres", "--profile", "ray")
    services = spec["services"]
    assert set(services) == {"app", "worker", "postgres", "ray-head", "ray-worker"}
    ours = {n: s for n, s in services.items() if n != "postgres"}
    assert {s["image"] for s in ours.values()} == {"constraint-lab:latest"}
    assert all(s["build"]["context"] == str(REPO) for s in ours.values())
    # everything that runs jobs or Ray tasks sees the data dir at the same path
    assert all(s["volumes"][0].startswith("clab-data:/data") for s in ours.values())
    assert services["ray-head"]["command"][:3] == ["ray", "start", "--head"]
    assert "--ray-client-server-port=10001" in services["ray-head"]["command"]
    assert services["ray-worker"]["command"][-1] == "--address=127.0.0.1:6379"
    gpu = services["ray-worker"]["deploy"]["resources"]["reservations"]["devices"]
    assert gpu == [{"driver": "nvidia", "count": 1, "capabilities": ["gpu"]}]
    assert services["worker"]["environment"]["CLAB_RAY_ADDRESS"] == ""  # unset: local pool
    profiles = {n: s.get("profiles") for n, s in services.items()}
    assert profiles == {"app": None, "worker": None, "postgres": ["postgres"],
                        "ray-head": ["ray"], "ray-worker": ["ray"]}  # fmt: skip


def test_compose_config_for_a_machine_of_a_cluster():
    """A second machine: the shared data dir bind-mounted, the head's address, and a worker
    (the Ray driver) pointed at the head's client port."""
    spec = compose_config("--profile", "ray", CLAB_DATA_HOST_DIR="/mnt/clab",
                          RAY_HEAD_ADDRESS="10.0.0.1:6379",
                          CLAB_RAY_ADDRESS="ray://host.docker.internal:10001")  # fmt: skip
    services = spec["services"]
    assert services["ray-worker"]["command"][-1] == "--address=10.0.0.1:6379"
    assert services["ray-worker"]["volumes"][0].startswith("/mnt/clab:/data")
    assert services["worker"]["environment"]["CLAB_RAY_ADDRESS"] == (
        "ray://host.docker.internal:10001")  # fmt: skip
