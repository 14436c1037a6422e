"""Record behaviour-regression fixtures (pre-refactor reference outputs).

Run from the repository root of the checkout to record, with that checkout first on the path:

    PYTHONPATH=$PWD python -m tests.regression.record_fixtures            # all fixtures
    PYTHONPATH=$PWD python -m tests.regression.record_fixtures --only teleop --out /tmp/fx

Each fixture is an ``np.savez_compressed`` file with no pickled objects (load with
``allow_pickle=False``):

* episode.data arrays under their own key (``actions``, ``joints``, ``teleop_p_WG``, ...),
* episode.stream arrays under ``stream/<key>`` (``stream/t``, ``stream/q_cmd``, ...),
* ``attrs_json``: 0-d unicode array, ``json.dumps(attrs, sort_keys=True)``,
* ``transport_error_json`` (episodes): what ``commit_episode`` adds to the stored attrs,
* ``recipe_json``: how the fixture was produced (function, arguments, commit).

The rollout fixture holds ``TrialRecord.arrays`` under their own keys and ``TrialRecord.meta``
as ``attrs_json``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
FIXTURES = HERE / "fixtures"

SCRIPTED = ((0, 9.0), (7, 16.0))  # (Demonstrator seed, grip_force_n)
PERTURB_SOURCE = (7, 16.0)  # the 16 N scripted episode
PERTURB_ETAS = (0.0025, 0.0)
PERTURB_ALPHA = 0.01
PERTURB_SEED = 0  # PerturbDatasetParams.seed; rng = default_rng([seed, source_index, attempt])
PERTURB_SOURCE_INDEX = 0
TELEOP_ENV_SEED = 3
TELEOP_TICKS = 150
LEFT, RIGHT = 0, 1


def _commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(HERE), "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()  # fmt: skip
    except Exception:  # noqa: BLE001
        return "unknown"


def _jsonable(o):  # noqa: ANN001, ANN202
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-able: {type(o)}")


def _js(obj) -> np.ndarray:  # noqa: ANN001
    return np.array(json.dumps(obj, sort_keys=True, default=_jsonable))


def _check_array(key: str, v: np.ndarray) -> np.ndarray:
    v = np.asarray(v)
    if v.dtype.kind not in "biufcU":
        raise TypeError(f"{key}: dtype {v.dtype} would need a pickle")
    return v


def save_episode(path: Path, data: dict, stream: dict, attrs: dict, recipe: dict,
                 extra: dict | None = None) -> None:  # fmt: skip
    out = {}
    for k, v in data.items():
        out[k] = _check_array(k, v)
    for k, v in stream.items():
        out[f"stream/{k}"] = _check_array(f"stream/{k}", v)
    out["attrs_json"] = _js(attrs)
    out["recipe_json"] = _js(recipe)
    for k, v in (extra or {}).items():
        out[k] = v
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **out)


def _transport_error(data: dict) -> np.ndarray:
    from worker.data.stats import episode_transport_error

    return _js(episode_transport_error(data))


# ---- a. scripted demonstrations (generate_demos) ---------------------------------------------


def scripted_episode(seed: int, grip_force_n: float):  # noqa: ANN201
    """One episode exactly as run_generate_demos makes it (processes=1, state mode,
    image_size 96, distribution "train"): the job's own demonstrator factory and runner."""
    from worker.jobs.datasets import _make_demonstrator, _run_demo

    demo = _make_demonstrator(96, "state", grip_force_n)
    try:
        data, stream, attrs, _rgb = _run_demo(demo, seed, "train")
    finally:
        demo.env.close()
    return data, stream, attrs


def record_scripted(out: Path, seed: int, grip: float) -> Path:
    data, stream, attrs = scripted_episode(seed, grip)
    recipe = {
        "fixture": "scripted", "commit": _commit(),
        "calls": [
            f"demo = worker.jobs.datasets._make_demonstrator(96, 'state', {grip})",
            f"data, stream, attrs, rgb = worker.jobs.datasets._run_demo(demo, {seed}, 'train')",
        ],
        "equivalent": (
            "Demonstrator(BimanualBoxEnv(EnvConfig(scene=SceneConfig(gripper=GripperSpec("
            f"finger_force={grip})), cameras=CameraConfig(width=96, height=96))), "
            f"ExpertConfig(images=False)).run(seed={seed}, distribution='train')"
        ),
        "seed": seed, "grip_force_n": grip,
    }  # fmt: skip
    p = out / f"scripted_seed{seed}.npz"
    save_episode(p, data, stream, attrs, recipe, {"transport_error_json": _transport_error(data)})
    return p


# ---- c. OU-perturbed regeneration (perturb_dataset) ------------------------------------------


def record_perturbed(out: Path, eta: float, source=None) -> Path:  # noqa: ANN001
    from worker.demos.perturb import regenerate
    from worker.jobs.datasets import _env_like

    seed, grip = PERTURB_SOURCE
    src = source or scripted_episode(seed, grip)
    s_data, s_stream, s_attrs = src
    env, images = _env_like(list(s_data), s_data, grip)
    try:
        rng = np.random.default_rng([PERTURB_SEED, PERTURB_SOURCE_INDEX, 0])
        data, stream, attrs = regenerate(
            env, s_data, s_stream, s_attrs, eta, PERTURB_ALPHA, "both", rng, images
        )
    finally:
        env.close()
    recipe = {
        "fixture": "perturbed", "commit": _commit(),
        "source": f"scripted_seed{seed}.npz (Demonstrator seed {seed}, {grip} N), in memory",
        "calls": [
            f"env, images = worker.jobs.datasets._env_like(list(src_data), src_data, {grip})",
            f"rng = np.random.default_rng([{PERTURB_SEED}, {PERTURB_SOURCE_INDEX}, 0])",
            f"data, stream, attrs = worker.demos.perturb.regenerate(env, src_data, src_stream, "
            f"src_attrs, {eta}, {PERTURB_ALPHA}, 'both', rng, images)  # images == False",
        ],
        "eta": eta, "alpha": PERTURB_ALPHA, "arm": "both", "attempt": 0,
        "source_outcome": s_attrs["outcome"]["outcome"],
    }  # fmt: skip
    name = f"perturbed_eta{eta:g}.npz"
    p = out / name
    save_episode(p, data, stream, attrs, recipe, {"transport_error_json": _transport_error(data)})
    return p


# ---- b. teleop through the real viser GUI ----------------------------------------------------


def _wait(pred, what: str, timeout: float = 10.0) -> None:  # noqa: ANN001
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return
        time.sleep(0.002)
    raise TimeoutError(f"timed out waiting for {what}")


def teleop_script(ui, client, session, intent=lambda s: s._intent):  # noqa: ANN001, ANN201
    """tick -> action; each action sends GUI messages through the websocket client and waits
    until the session's intent (read by `intent(session)`: the code being recorded or checked
    decides how) shows them, before that tick's session.step()."""
    from worker.teleop.viser_ui import wxyz_of

    def move(arm: int, delta):  # noqa: ANN001, ANN202
        def do() -> None:
            X = session.intent_pose(arm)
            target = X[:3, 3] + np.asarray(delta, dtype=float)
            client.drag_gizmo(f"/target_{('left', 'right')[arm]}", wxyz_of(X), target)
            _wait(lambda: np.allclose(session.intent_pose(arm)[:3, 3], target, rtol=0,
                                      atol=1e-12), f"gizmo {arm}")  # fmt: skip

        return do

    def grip_close() -> None:
        for a in (LEFT, RIGHT):
            client.set_gui(ui.grips[a]._impl.uuid, True)
        _wait(lambda: list(intent(session).grip) == [1.0, 1.0], "grip")

    def lock(on: bool):  # noqa: ANN202
        def do() -> None:
            if on:
                client.set_gui(ui.control._impl.uuid, "left")
                _wait(lambda: ui.control.value == "left", "control dropdown")
            client.set_gui(ui.lock._impl.uuid, on)
            _wait(lambda: intent(session).lock == on, f"lock {on}")

        return do

    def elbow() -> None:
        value = float(ui.sliders[LEFT].value) + 10.0
        client.set_gui(ui.sliders[LEFT]._impl.uuid, value)
        _wait(lambda: math.isclose(intent(session).psi[LEFT], math.radians(value),
                                   rel_tol=0, abs_tol=1e-15), "elbow")  # fmt: skip

    return {
        5: ("grip close (both checkboxes)", grip_close),
        20: ("left gizmo +4 cm z", move(LEFT, [0.0, 0.0, 0.04])),
        40: ("lock on, control arm left", lock(True)),
        60: ("left gizmo +3 cm x", move(LEFT, [0.03, 0.0, 0.0])),
        80: ("left elbow slider +10 deg", elbow),
        110: ("lock off", lock(False)),
    }


def teleop_episode(intent=lambda s: s._intent):  # noqa: ANN001, ANN201
    """The teleop test wiring (tests/teleop/conftest.py + test_viser_ui.py), stepped by hand."""
    from tests.teleop.viser_client import ViserClient
    from worker.jobs.teleop import start_viser
    from worker.sim.env import BimanualBoxEnv, EnvConfig
    from worker.teleop.session import TeleopSession
    from worker.teleop.viser_ui import TeleopUI

    env = BimanualBoxEnv(EnvConfig(cameras=None))
    env.reset(seed=TELEOP_ENV_SEED)
    session = TeleopSession(env)
    server, url = start_viser((18300, 18399))
    ui = TeleopUI(server, session, lambda ep, name: "saved")
    client = ViserClient(url)
    try:
        _wait(lambda: server.get_clients(), "client connect")
        script = teleop_script(ui, client, session, intent)
        session.record_start()
        for tick in range(TELEOP_TICKS):
            if tick in script:
                script[tick][1]()
            session.step()
        ep = session.record_stop()
        status = session.status()
    finally:
        client.close()
        server.stop()
        env.close()
    return ep, {k: v[0] for k, v in script.items()}, status


def record_teleop(out: Path, repeat: int = 2) -> Path:
    eps = []
    for _ in range(repeat):
        ep, script, status = teleop_episode()
        eps.append(ep)
    ep = eps[0]
    for other in eps[1:]:
        _assert_same_episode(ep, other)
    recipe = {
        "fixture": "teleop", "commit": _commit(),
        "env": f"BimanualBoxEnv(EnvConfig(cameras=None)); env.reset(seed={TELEOP_ENV_SEED})",
        "session": "TeleopSession(env) (default SessionConfig)",
        "ui": "TeleopUI(server, session, save) on worker.jobs.teleop.start_viser((18300, 18399))",
        "client": "tests.teleop.viser_client.ViserClient(url)",
        "ticks": TELEOP_TICKS,
        "script": {str(k): v for k, v in script.items()},
        "final_status": status.line(),
        "repeat_identical": repeat,
    }  # fmt: skip
    p = out / "teleop_ws.npz"
    save_episode(p, ep.data, ep.stream, ep.attrs, recipe,
                 {"transport_error_json": _transport_error(ep.data)})  # fmt: skip
    return p


def _assert_same_episode(a, b) -> None:  # noqa: ANN001
    for part in ("data", "stream"):
        da, db = getattr(a, part), getattr(b, part)
        assert set(da) == set(db), part
        for k in da:
            x, y = np.asarray(da[k]), np.asarray(db[k])
            assert x.dtype == y.dtype and x.shape == y.shape, (part, k)
            assert x.tobytes() == y.tobytes(), f"not deterministic: {part}[{k}]"
    assert json.dumps(a.attrs, sort_keys=True, default=_jsonable) == json.dumps(
        b.attrs, sort_keys=True, default=_jsonable
    ), "attrs differ"


# ---- d. evaluation trial of the scripted baseline --------------------------------------------


def record_rollout(out: Path) -> Path:
    from worker.evaluation.baselines import ScriptedPolicy
    from worker.evaluation.rollout import RolloutConfig, make_env, run_trial

    policy = ScriptedPolicy()
    # run_evaluate's config for the scripted baseline: defaults, finger_force = the 9 N world
    cfg = RolloutConfig(finger_force=9.0)
    env = make_env(policy, cfg)
    try:
        rec = run_trial(env, policy, 0, 0, cfg)
    finally:
        env.close()
        policy.close()
    recipe = {
        "fixture": "rollout", "commit": _commit(),
        "calls": [
            "policy = worker.evaluation.baselines.ScriptedPolicy()",
            "cfg = worker.evaluation.rollout.RolloutConfig(finger_force=9.0)",
            "env = worker.evaluation.rollout.make_env(policy, cfg)",
            "rec = worker.evaluation.rollout.run_trial(env, policy, 0, 0, cfg)",
        ],
        "nondeterministic": ["chunk_infer_s", "attrs.timing"],
    }  # fmt: skip
    arrays = {k: _check_array(k, v) for k, v in rec.arrays.items()}
    p = out / "rollout_scripted.npz"
    np.savez_compressed(p, **arrays, attrs_json=_js(rec.meta), recipe_json=_js(recipe))
    return p


# ---- main ------------------------------------------------------------------------------------


def summary(paths: list[Path], timings: dict[str, float]) -> None:
    for p in paths:
        f = np.load(p, allow_pickle=False)
        print(f"\n{p.name}  ({p.stat().st_size / 1024:.1f} KiB, {timings.get(p.name, 0):.1f} s)")
        for k in f.files:
            v = f[k]
            shown = "" if v.ndim else f"  {str(v)[:70]}..." if v.dtype.kind == "U" else f" {v}"
            print(f"  {k:28s} {str(v.dtype):8s} {str(v.shape):16s}{shown}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=FIXTURES)
    ap.add_argument("--only", default="scripted,teleop,perturbed,rollout")
    ap.add_argument("--teleop-repeat", type=int, default=2, help="runs that must be identical")
    args = ap.parse_args(argv)
    only = set(args.only.split(","))
    import worker

    print("worker from", worker.__file__, "commit", _commit(), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    paths, timings = [], {}

    def timed(fn, *a):  # noqa: ANN001, ANN002, ANN202
        t0 = time.process_time(), time.perf_counter()
        p = fn(*a)
        cpu, wall = time.process_time() - t0[0], time.perf_counter() - t0[1]
        timings[p.name] = wall
        print(f"{p.name}: {wall:.1f} s wall, {cpu:.1f} s CPU", flush=True)
        paths.append(p)
        return p

    if "scripted" in only:
        for seed, grip in SCRIPTED:
            timed(record_scripted, args.out, seed, grip)
    if "teleop" in only:
        timed(record_teleop, args.out, args.teleop_repeat)
    if "perturbed" in only:
        src = scripted_episode(*PERTURB_SOURCE)
        for eta in PERTURB_ETAS:
            timed(record_perturbed, args.out, eta, src)
    if "rollout" in only:
        timed(record_rollout, args.out)
    summary(paths, timings)
    return 0


if __name__ == "__main__":
    sys.exit(main())
