"""A study survives its worker being SIGKILLed mid-study: the killed job is retried after its
lease, everything that had finished is reused, and a resubmission afterwards schedules nothing."""

from __future__ import annotations

import signal

from control.db import session_scope
from control.models import Job, JobState, Study
from control.studies import StudyDefinition, job_ids, submit
from control.study_report import study_status
from tests.conftest import wait_until

ONE_BY_TWO = {
    "name": "crash", "sizes": [2], "levels": [{"name": "L0", "eta": 0.0},
                                           {"name": "L3", "eta": 0.005}],
    "source": {"kind": "generate", "n_episodes": 3, "seed": 1},
    "train": {"preset": "smoke", "overrides": {"train.num_steps": 150}},
    "evaluation": {"n_trials": 1, "max_duration_s": 5.0},
    "analysis": False,
}  # fmt: skip


def _jobs(queue, defn: StudyDefinition) -> dict[str, Job]:  # noqa: ANN001
    """The study's jobs by plan name (source, level/L0, train/2/L0/s0, ...)."""
    with session_scope(queue.sessions) as s:
        found = job_ids(s, defn)
        s.expunge_all()
    return found


def _status(queue, study_id: int):  # noqa: ANN001, ANN202
    with session_scope(queue.sessions) as s:
        return study_status(s, s.get(Study, study_id))


def test_sigkill_mid_study_resumes_and_reuses_what_finished(queue, workers):
    defn = StudyDefinition.model_validate(ONE_BY_TWO)
    with session_scope(queue.sessions) as s:
        study_id = submit(s, defn).study.id

    def training_under_way() -> str | None:
        running = [
            n for n, j in _jobs(queue, defn).items()
            if j.kind == "train_policy" and j.state == JobState.running.value and j.progress > 0
        ]  # fmt: skip
        return running[0] if running else None

    victim = workers.start("--worker-id", "victim")
    killed = wait_until(training_under_way, timeout=900, what="a training job under way")
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=10)
    before = _jobs(queue, defn)
    done_before = {n: j.finished_at for n, j in before.items() if j.state == "succeeded"}
    assert {"source", "level/L0", "level/L3", "subsets"} <= set(done_before)
    assert before[killed].state == JobState.running.value  # nobody told the DB

    workers.start("--worker-id", "rescuer")
    final = wait_until(
        lambda: (st := _status(queue, study_id)).state in ("succeeded", "failed") and st,
        timeout=1200,  # generous: a loaded 2-core host
        what="the study to finish",
    )
    assert final.state == "succeeded", final
    assert all(c.state == "succeeded" and c.run_id is not None for c in final.cells)
    after = _jobs(queue, defn)
    # what had finished was not run again; the killed job ran once more, by the rescuer
    assert {n: after[n].finished_at for n in done_before} == done_before
    assert all(after[n].attempts == 1 for n in done_before)
    assert after[killed].attempts == 2 and after[killed].last_worker == "rescuer"
    assert all(j.attempts == 1 for n, j in after.items() if n not in {*done_before, killed})
    with session_scope(queue.sessions) as s:
        again = submit(s, defn)
    assert (again.created, again.reused) == (0, len(after))
