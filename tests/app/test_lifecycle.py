"""Delete and archive of datasets, policies and evaluation runs over real HTTP on a real DB:
refusals name what depends on the item, a delete removes its rows (checked in the DB) and only
its own files (checked on disk, inside the data dir), archived items leave the lists and the
forms' dropdowns and come back."""

from __future__ import annotations

import re
from pathlib import Path

import httpx
import pytest
from sqlalchemy import func, select

from control.db import make_engine, make_session_factory, session_scope
from control.models import Dataset, Episode, EvalRun, EvalTrial, Job, Policy, Study
from control.world import WORLDS

WORLD = WORLDS["tight-9N"].model_dump(mode="json")


class Rows:
    """Adds rows to the test's DB and reads them back (one engine per test)."""

    def __init__(self, settings) -> None:  # noqa: ANN001
        self.engine = make_engine(settings.db_url)
        self.sessions = make_session_factory(self.engine)
        self.data_dir: Path = settings.data_dir

    def add(self, *rows: object) -> list[int]:
        with session_scope(self.sessions) as s:
            s.add_all(rows)
            s.flush()
            return [r.id for r in rows]

    def count(self, model: type, *where: object) -> int:
        with session_scope(self.sessions) as s:
            return int(s.scalar(select(func.count()).select_from(model).where(*where)) or 0)

    def set_state(self, job_id: int, state: str) -> None:
        with session_scope(self.sessions) as s:
            s.get(Job, job_id).state = state

    def archived_at(self, model: type, row_id: int):  # noqa: ANN201
        with session_scope(self.sessions) as s:
            return s.get(model, row_id).archived_at

    def job(self, kind: str, state: str = "succeeded", **params: object) -> int:
        return self.add(Job(kind=kind, params=params, state=state))[0]

    def policy(self, name: str = "pol", state: str = "succeeded", run_dir: str | None = None,
               study_id: int | None = None, dataset_id: int | None = None) -> int:  # fmt: skip
        """A trained policy: its job and, by default, a run folder with a checkpoint."""
        (job,) = self.add(Job(kind="train_policy", params={}, state=state, study_id=study_id))
        run_dir = run_dir if run_dir is not None else f"policies/job_{job:06d}"
        ckpt = f"{run_dir}/checkpoints/step_000010"
        touch(self.data_dir / ckpt / "model.safetensors")
        touch(self.data_dir / run_dir / "metrics.jsonl")
        policy = Policy(
            name=name, preset="smoke", config={}, job_id=job, dataset_id=dataset_id,
            checkpoint_path=ckpt, metrics={"run_dir": run_dir}, world=WORLD,
        )  # fmt: skip
        return self.add(policy)[0]

    def run(self, policy_id: int | None, state: str = "succeeded", out_dir: str | None = None,
            study_id: int | None = None, n_trials: int = 2) -> int:  # fmt: skip
        """An evaluation run: its job, its trials and their records under its out_dir."""
        (job,) = self.add(Job(kind="evaluate", params={}, state=state, study_id=study_id))
        out_dir = out_dir if out_dir is not None else f"evals/job_{job:06d}"
        baseline = None if policy_id else "scripted"
        (run,) = self.add(EvalRun(
            policy_id=policy_id, baseline=baseline, job_id=job, n_trials=n_trials,
            params={"out_dir": out_dir}, world=WORLD,
        ))  # fmt: skip
        for i in range(n_trials):
            rel = f"{out_dir}/trials/trial_{i:04d}.npz"
            touch(self.data_dir / rel)
            self.add(EvalTrial(run_id=run, index=i, seed=i, outcome="I", artifact_path=rel))
        return run

    def files(self, model: type, row_id: int) -> Path:
        """The folder a policy's run or a run's trial records are in."""
        with session_scope(self.sessions) as s:
            row = s.get(model, row_id)
            rel = row.metrics["run_dir"] if model is Policy else row.params["out_dir"]
        return self.data_dir / rel

    def dataset(self, name: str = "demo") -> int:
        (ds,) = self.add(Dataset(name=name, kind="scripted", world=WORLD))
        self.add(Episode(dataset_id=ds, index=0, length=5))
        return ds


def touch(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")


@pytest.fixture
def rows(settings):  # noqa: ANN201
    r = Rows(settings)
    yield r
    r.engine.dispose()


def refusal(r: httpx.Response) -> tuple[list, str]:
    assert r.status_code == 409, r.text
    (item,) = r.json()["detail"]
    return item["loc"], item["msg"]


def test_unknown_ids_are_404_naming_the_path_field(live_app):
    url = live_app.url
    for path, field in (("policies", "policy_id"), ("evals", "run_id")):
        r = httpx.delete(f"{url}/api/{path}/999?confirm=true")
        assert r.status_code == 404 and r.json()["detail"][0]["loc"] == ["path", field], r.text
    for path, field in (("datasets", "dataset_id"), ("policies", "policy_id"), ("evals", "run_id")):
        for action in ("archive", "unarchive"):
            r = httpx.post(f"{url}/api/{path}/999/{action}")
            assert r.status_code == 404 and r.json()["detail"][0]["loc"] == ["path", field]


def test_a_policy_goes_only_after_its_runs_and_takes_only_its_files(live_app, rows):
    url, data = live_app.url, rows.data_dir
    policy = rows.policy("cpu16")
    run = rows.run(policy)
    other = rows.policy("other")  # its files stay
    touch(data / "evals" / "keep.txt")
    run_dir, out_dir = rows.files(Policy, policy), rows.files(EvalRun, run)
    assert (run_dir / "checkpoints").is_dir() and (out_dir / "trials").is_dir()

    loc, msg = refusal(httpx.delete(f"{url}/api/policies/{policy}?confirm=true"))
    assert loc == ["path", "policy_id"]
    assert msg == f"policy {policy} 'cpu16' is used by evaluation run {run}"
    assert rows.count(Policy, Policy.id == policy) == 1 and run_dir.is_dir()

    loc, msg = refusal(httpx.delete(f"{url}/api/evals/{run}"))  # a good run needs confirm
    assert loc == ["query", "confirm"] and "holds 2 trials" in msg
    assert httpx.delete(f"{url}/api/evals/{run}?confirm=true").status_code == 204
    assert httpx.get(f"{url}/api/evals/{run}").status_code == 404
    assert rows.count(EvalRun, EvalRun.id == run) == 0
    assert rows.count(EvalTrial, EvalTrial.run_id == run) == 0
    assert not out_dir.exists() and (data / "evals" / "keep.txt").is_file()

    loc, _ = refusal(httpx.delete(f"{url}/api/policies/{policy}"))
    assert loc == ["query", "confirm"]
    assert httpx.delete(f"{url}/api/policies/{policy}?confirm=true").status_code == 204
    assert httpx.get(f"{url}/api/policies/{policy}").status_code == 404
    assert rows.count(Policy, Policy.id == policy) == 0
    assert not run_dir.exists()
    other_ckpt = rows.files(Policy, other) / "checkpoints" / "step_000010" / "model.safetensors"
    assert other_ckpt.is_file()
    assert [p["id"] for p in httpx.get(f"{url}/api/policies").json()] == [other]


def test_active_jobs_and_studies_block_a_delete(live_app, rows):
    url = live_app.url
    # a queued evaluation of the policy
    policy = rows.policy("evaluated-next")
    job = rows.job("evaluate", "queued", policy_id=policy, n_trials=1)
    _, msg = refusal(httpx.delete(f"{url}/api/policies/{policy}?confirm=true"))
    assert msg == f"policy {policy} 'evaluated-next' is used by queued job {job} (evaluate)"
    rows.set_state(job, "cancelled")  # a finished job no longer counts
    assert httpx.delete(f"{url}/api/policies/{policy}?confirm=true").status_code == 204

    # its own training job still running
    training = rows.policy("training", state="running")
    _, msg = refusal(httpx.delete(f"{url}/api/policies/{training}?confirm=true"))
    assert re.fullmatch(rf"policy {training} 'training': its job \d+ is still running", msg)

    # trained by a study
    (study,) = rows.add(Study(name="grid-a", config={}))
    owned = rows.policy("cell", study_id=study)
    _, msg = refusal(httpx.delete(f"{url}/api/policies/{owned}?confirm=true"))
    assert msg == f"policy {owned} 'cell' is used by study {study} 'grid-a'"
    owned_run = rows.run(None, study_id=study)
    _, msg = refusal(httpx.delete(f"{url}/api/evals/{owned_run}?confirm=true"))
    assert msg == f"evaluation run {owned_run} is used by study {study} 'grid-a'"

    # a running analysis of the run, a queued replay of one of its trials
    run = rows.run(None)
    analysis = rows.job("analyze_run", "running", run_id=run)
    with session_scope(rows.sessions) as s:
        trial = s.scalar(select(EvalTrial.id).where(EvalTrial.run_id == run, EvalTrial.index == 1))
    replay = rows.job("teleop_replay", "queued", trial_id=trial)
    _, msg = refusal(httpx.delete(f"{url}/api/evals/{run}?confirm=true"))
    assert msg == (
        f"evaluation run {run} is used by running job {analysis} (analyze_run), "
        f"queued job {replay} (teleop_replay)"
    )
    rows.set_state(analysis, "succeeded")
    rows.set_state(replay, "cancelled")
    assert httpx.delete(f"{url}/api/evals/{run}?confirm=true").status_code == 204
    assert rows.count(EvalRun, EvalRun.id == run) == 0


def test_what_a_failed_job_left_goes_without_confirm(live_app, rows):
    url = live_app.url
    policy = rows.policy("broken", state="failed")
    run = rows.run(None, state="failed")
    assert httpx.delete(f"{url}/api/policies/{policy}").status_code == 204
    assert httpx.delete(f"{url}/api/evals/{run}").status_code == 204
    assert rows.count(Policy) == 0 and rows.count(EvalRun) == 0


def test_paths_outside_shared_or_at_the_top_of_the_data_dir_are_kept(live_app, rows, tmp_path):
    url, data = live_app.url, rows.data_dir
    outside = tmp_path / "outside"  # the data dir is tmp_path/var: ../outside leaves it
    escaping = rows.policy("escaping", run_dir="../outside")
    top = rows.policy("top", run_dir="policies")
    absolute = rows.run(None, out_dir=str(tmp_path / "abs"))
    shared_a, shared_b = (
        rows.run(None, out_dir="evals/shared"),
        rows.run(None, out_dir="evals/shared"),
    )
    for policy in (escaping, top):
        assert httpx.delete(f"{url}/api/policies/{policy}?confirm=true").status_code == 204
    for run in (absolute, shared_a):
        assert httpx.delete(f"{url}/api/evals/{run}?confirm=true").status_code == 204
    assert (outside / "metrics.jsonl").is_file()  # the row went, the files stayed
    assert (data / "policies" / "metrics.jsonl").is_file()
    assert (tmp_path / "abs" / "trials" / "trial_0000.npz").is_file()
    assert (data / "evals" / "shared" / "trials").is_dir()  # run b still points at it
    assert rows.count(Policy) == 0 and rows.count(EvalRun) == 1
    assert httpx.delete(f"{url}/api/evals/{shared_b}?confirm=true").status_code == 204
    assert not (data / "evals" / "shared").exists()


def test_archived_items_leave_lists_and_dropdowns_and_come_back(live_app, rows):
    url = live_app.url
    ds = rows.dataset("old-demos")
    keep_ds = rows.dataset("new-demos")
    policy = rows.policy("old-policy", dataset_id=ds)
    run = rows.run(policy)
    items = (("datasets", ds, Dataset), ("policies", policy, Policy), ("evals", run, EvalRun))

    def ids(path: str, **params: str) -> list[int]:
        r = httpx.get(f"{url}/api/{path}", params=params)
        assert r.status_code == 200, r.text
        return [x["id"] for x in r.json()]

    for path, item, model in items:
        r = httpx.post(f"{url}/api/{path}/{item}/archive")
        assert r.status_code == 200 and r.json()["archived"] is True, r.text
        first = rows.archived_at(model, item)
        assert first is not None
        assert httpx.post(f"{url}/api/{path}/{item}/archive").json()["archived"] is True
        assert rows.archived_at(model, item) == first  # archiving twice keeps the first stamp
        assert item not in ids(path)
        assert item in ids(path, archived="true")
        listed = {x["id"]: x for x in httpx.get(f"{url}/api/{path}?archived=true").json()}
        assert listed[item]["archived"] is True
        assert httpx.get(f"{url}/api/{path}/{item}").json()["archived"] is True
    assert ids("datasets") == [keep_ds]
    assert ids("evals", runs=str(run)) == [run]  # runs asked for by id come archived or not
    # archived, not deleted: the files and the dependants stay, and so does the refusal
    _, msg = refusal(httpx.delete(f"{url}/api/policies/{policy}?confirm=true"))
    assert f"evaluation run {run} (archived)" in msg

    # the pages: out of the tables and the forms' dropdowns, back with ?archived=true
    training = httpx.get(f"{url}/training").text
    assert f'<option value="{ds}">' not in training and f'<option value="{keep_ds}">' in training
    assert f'data-policy-id="{policy}"' not in training
    assert f'data-policy-id="{policy}"' in httpx.get(f"{url}/training?archived=true").text
    evaluation = httpx.get(f"{url}/evaluation").text
    assert (
        f'<option value="{policy}">' not in evaluation and f'data-run-id="{run}"' not in evaluation
    )
    assert f'data-run-id="{run}"' in httpx.get(f"{url}/evaluation?archived=true").text
    datasets = httpx.get(f"{url}/datasets").text
    assert f'data-dataset-id="{ds}"' not in datasets and 'href="?archived=true"' in datasets
    shown = httpx.get(f"{url}/datasets?archived=true").text
    assert f'data-dataset-id="{ds}"' in shown and f'<option value="{ds}"' not in shown
    assert f'<option value="{ds}"' not in httpx.get(f"{url}/studies").text
    page = httpx.get(f"{url}/datasets/{ds}").text
    assert 'data-archived="true"' in page and "archived-badge" in page

    for path, item, model in items:
        r = httpx.post(f"{url}/api/{path}/{item}/unarchive")
        assert r.status_code == 200 and r.json() == {
            "collection": path,
            "id": item,
            "archived": False,
            "archived_at": None,
        }
        assert rows.archived_at(model, item) is None and item in ids(path)
    assert f'<option value="{ds}">' in httpx.get(f"{url}/training").text


def test_the_openapi_document_declares_the_refusals(live_app):
    paths = httpx.get(f"{live_app.url}/openapi.json").json()["paths"]
    for path in ("/api/policies/{policy_id}", "/api/evals/{run_id}"):
        assert {"204", "404", "409", "422"} <= set(paths[path]["delete"]["responses"]), path
    for path in ("/api/datasets/{dataset_id}", "/api/policies/{policy_id}", "/api/evals/{run_id}"):
        for action in ("archive", "unarchive"):
            assert "404" in paths[f"{path}/{action}"]["post"]["responses"]
    # no catch-all: another POST under an item is still an undeclared method (405)
    for path in ("/api/policies/1/checkpoint", "/api/datasets/1/episodes"):
        assert httpx.post(f"{live_app.url}{path}").status_code == 405, path
