"""docker-compose.yml cannot run here (no Docker engine); check it parses and is consistent."""

from __future__ import annotations

import yaml

from tests.conftest import REPO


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
