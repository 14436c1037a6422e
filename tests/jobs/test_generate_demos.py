"""generate_demos through real worker processes, the real simulation, a real store and DB."""

from __future__ import annotations

import signal

import numpy as np
from sqlalchemy import select

from control.db import make_engine, make_session_factory, session_scope
from control.models import Dataset, Episode
from tests.conftest import wait_until
from worker.data.artifacts import episode_dir, load_stream
from worker.data.store import EpisodeStore


def _rows(settings, dataset_id):
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        ds = s.get(Dataset, dataset_id)
        eps = list(s.scalars(select(Episode).where(Episode.dataset_id == dataset_id)))
        out = ds, sorted(eps, key=lambda e: e.index)
    engine.dispose()
    return out


def test_generate_small_dataset_store_db_and_artifacts_agree(settings, queue, workers):
    job = queue.enqueue("generate_demos", {"name": "tiny", "n_episodes": 2, "seed": 3})
    assert workers.start("--exit-when-idle").wait(timeout=400) == 0
    final = queue.get(job.id)
    assert final.state == "succeeded", final.error
    ds, eps = _rows(settings, final.result["dataset_id"])
    store = EpisodeStore.open(settings.data_dir / ds.store_path)
    assert store.n_episodes == len(eps) == 2
    assert ds.stats["episodes"] == 2 and sum(ds.stats["outcomes"].values()) == 2
    # the lock is exact on the commanded joints: Table I errors of a clean dataset are ~0
    assert ds.stats["transport_pos_err_cm_mean"] < 1e-8
    for e in eps:
        data = store.episode(e.index)
        assert len(data["actions"]) == e.length and data["actions"].shape[1] == 16
        assert e.outcome_auto in {"I", "II", "III", "IV"} and e.seed is not None
        assert e.include == (e.outcome_auto == "I")  # failed demos stay out of training
        stream = load_stream(store.path, e.index)
        assert stream["q_cmd"].shape[1] == 14 and len(stream["t"]) > e.length
        assert (episode_dir(store.path, e.index) / "thumbnail.png").stat().st_size > 100
    # per-episode seeds derive from the dataset seed alone, and a seed reproduces its episode:
    # a fresh demonstrator run in the dataset's world records the same actions bit for bit
    from control.job_kinds import GenerateDemosParams
    from worker.jobs.datasets import _make_demonstrator, episode_seed

    assert [e.seed for e in eps] == [episode_seed(3, k) for k in range(2)]
    assert len({e.seed for e in eps}) == 2
    world = GenerateDemosParams(name="tiny", seed=3).dataset_world()
    demo = _make_demonstrator(world)
    try:
        again = demo.run(seed=eps[1].seed, distribution="train")
    finally:
        demo.env.close()
    assert np.array_equal(again.data["actions"], store.episode(1)["actions"])


def test_worker_killed_mid_generation_leaves_store_and_db_consistent(settings, queue, workers):
    job = queue.enqueue("generate_demos", {"name": "crashy", "n_episodes": 3, "seed": 5})
    victim = workers.start("--worker-id", "victim")

    def one_committed():
        j = queue.get(job.id)
        return j.result is None and j.message.startswith("1/3")

    wait_until(one_committed, timeout=300, what="first episode committed")
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=10)
    workers.start("--worker-id", "rescuer")
    final = wait_until(
        lambda: (j := queue.get(job.id)).state in ("succeeded", "failed") and j,
        timeout=600,
        what="resumed job",
    )
    assert final.state == "succeeded", final.error
    assert final.attempts == 2
    ds, eps = _rows(settings, final.result["dataset_id"])
    store = EpisodeStore.open(settings.data_dir / ds.store_path)
    assert [e.index for e in eps] == list(range(store.n_episodes)) == [0, 1, 2]
    ends = store.episode_ends
    assert np.all(np.diff(np.concatenate([[0], ends])) == [e.length for e in eps])
    for key in store.keys:
        assert store.array(key).shape[0] == ends[-1]  # no rows of a torn episode remain
    assert ds.stats["resumed_at"] >= 1


def test_failed_demonstrations_are_kept_but_excluded_from_training():
    from worker.jobs.datasets import _episode_row

    rows = {
        o: _episode_row(1, 0, 10, {"outcome": {"outcome": o}} if o else {})
        for o in ("I", "II", "III", "IV", None)
    }
    assert {o: r.include for o, r in rows.items()} == {
        "I": True, "II": False, "III": False, "IV": False, None: True
    }  # fmt: skip
    assert rows["III"].outcome_auto == "III"  # kept, labelled, re-includable from the page
