"""Benchmark: analytic stereographic-SEW IK vs iterative baselines, on the same targets.

Prints single-solve median microseconds (best of 3 round-medians, worst in brackets),
batched solves/s, a warm-started pinocchio damped-least-squares IK (to 1e-10) and
pybullet.calculateInverseKinematics (default and high-accuracy settings) with success rate,
final error and psi drift, the ratios, and one transform-locked bimanual step.
Run: .venv/bin/python bench/bench_ik.py   (about a minute)
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.robot import fastse3, geometry, model  # noqa: E402
from worker.robot.ik import SewIK  # noqa: E402
from worker.robot.kinematics import fk_chain  # noqa: E402
from worker.robot.lock import TransformLock  # noqa: E402

N_SINGLE = 2000
N_PIN = 1000
N_PB = 500
N_PB_ACC = 60
ROUNDS = 3
SEED = 0


def rounds(fn, items, n_rounds=ROUNDS):
    """Per-call times (s) over items, n_rounds times -> (best median, worst median) in us."""
    meds = []
    clock = time.perf_counter
    for _ in range(n_rounds):
        ts = np.empty(len(items))
        for k, it in enumerate(items):
            t0 = clock()
            fn(it)
            ts[k] = clock() - t0
        meds.append(float(np.median(ts)))
    return 1e6 * min(meds), 1e6 * max(meds)


def fmt(t):
    return f"{t[0]:8.2f} us ({t[1]:.2f})"


def main() -> None:
    rng = np.random.default_rng(SEED)
    ik = SewIK()
    q_true = rng.uniform(model.Q_LO, model.Q_HI, (N_SINGLE, 7))
    seeds = np.clip(q_true + rng.normal(0.0, 0.1, q_true.shape), model.Q_LO, model.Q_HI)
    targets = [ik.fk(q) for q in q_true]
    X_all = np.array([t[0] for t in targets])
    psi_all = np.array([t[1] for t in targets])
    T_all = [fastse3.from_matrix(X) for X in X_all]
    import os
    import platform

    load = os.getloadavg()
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs, "
        f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (others share the machine)"
    )
    print(f"targets: {N_SINGLE} random in-limit configurations (seed {SEED}); "
          f"warm seeds q + N(0, 0.1 rad)")  # fmt: skip

    # ------------------------------------------------------------ analytic, single
    items = list(range(N_SINGLE))
    seeds_t = [tuple(s) for s in seeds.tolist()]
    t_base = rounds(lambda k: ik.solve_base(T_all[k], psi_all[k], seeds_t[k]), items)
    t_hot = rounds(lambda k: ik.nearest_floats(T_all[k], psi_all[k], seeds_t[k]), items)
    t_api = rounds(lambda k: ik.ik_nearest(X_all[k], psi_all[k], seeds[k]), items)
    t_all = rounds(lambda k: ik.ik_all(X_all[k], psi_all[k]), items)
    t_fk = rounds(lambda k: fk_chain(seeds_t[k]), items)
    res = [ik.ik_nearest(X_all[k], psi_all[k], seeds[k]) for k in items]
    ok = np.array([r.ok for r in res])
    err = np.array([geometry.pose_error(X_all[k], ik.fk(r.q)[0]) for k, r in enumerate(res)])
    print("\n== analytic SEW IK (pure-Python floats) ==")
    print(f"FK fk_chain                                   {fmt(t_fk)}")
    print(f"IK core (base solution, 8 branches implicit)  {fmt(t_base)}")
    print(f"ik nearest, hot path (limits+nearest+FK check){fmt(t_hot)}")
    print(f"ik_nearest public (+ input validation, numpy) {fmt(t_api)}")
    print(f"ik_all public (8 branches + flags, numpy out) {fmt(t_all)}")
    print(
        f"success {ok.mean():.2%} (nearest branch, warm seed); max error "
        f"{err[:, 0].max():.1e} m / {err[:, 1].max():.1e} rad; psi drift 0 (psi is an input)"
    )

    # ------------------------------------------------------------ analytic, batch
    print("\n== analytic SEW IK, numpy batch (nearest choice, limits, validation) ==")
    batch_rate = {}
    for n in (10_000, 100_000):
        reps = n // N_SINGLE
        Xb, pb_, qb = (
            np.tile(X_all, (reps, 1, 1)),
            np.tile(psi_all, reps),
            np.tile(seeds, (reps, 1)),
        )
        best = math.inf
        worst = 0.0
        for _ in range(ROUNDS):
            t0 = time.perf_counter()
            out = ik.ik_batch(Xb, pb_, qb)
            dt = time.perf_counter() - t0
            best, worst = min(best, dt), max(worst, dt)
        batch_rate[n] = n / best
        assert np.all(out.status == 0)
        print(f"N = {n:6d}: {n / best / 1e3:8.1f} k solves/s ({n / worst / 1e3:.1f} k)")
        t0 = time.perf_counter()
        ik.ik_batch(Xb, pb_, qb, validate=False)
        print(
            f"           {n / (time.perf_counter() - t0) / 1e3:8.1f} k solves/s without validation"
        )

    # ------------------------------------------------------------ pinocchio DLS
    import pinocchio as pin

    from worker.robot.pinocchio_model import single_arm_model
    from worker.robot.sew import psi as psi_of

    m, fid = single_arm_model()
    d = m.createData()

    def dls(q0, X_goal, tol=1e-10, lam=1e-10, max_iter=100):
        q = q0.copy()
        M_goal = pin.SE3(X_goal)
        for it in range(max_iter):
            pin.forwardKinematics(m, d, q)
            pin.updateFramePlacement(m, d, fid)
            iMd = d.oMf[fid].actInv(M_goal)
            e = pin.log6(iMd).vector
            if np.linalg.norm(e) < tol:
                return q, it, True
            J = pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL)
            J = -pin.Jlog6(iMd.inverse()) @ J
            v = -J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), e)
            q = pin.integrate(m, q, v)
        return q, max_iter, False

    def baseline_stats(name, qs, conv, k_idx, t):
        qs = np.asarray(qs)
        inlim = np.all((qs >= model.Q_LO) & (qs <= model.Q_HI), axis=1)
        e = np.array(
            [geometry.pose_error(X_all[k], ik.fk(q)[0]) for k, q in zip(k_idx, qs, strict=True)]
        )
        drift = np.array([abs(math.remainder(psi_of(q) - psi_all[k], 2 * math.pi))
                          for k, q in zip(k_idx, qs, strict=True)])  # fmt: skip
        strict = (e[:, 0] < 1e-9) & (e[:, 1] < 1e-9) & inlim
        print(f"{name}: {fmt(t)} per solve")
        conv_txt = "n/a (no flag returned)" if conv is None else f"{np.mean(conv):.1%}"
        print(
            f"    converged {conv_txt}, in limits {inlim.mean():.1%}, "
            f"< 1e-9 m/rad and in limits {strict.mean():.1%}"
        )
        print(
            f"    error median {np.median(e[:, 0]):.1e} m / {np.median(e[:, 1]):.1e} rad, "
            f"p90 {np.quantile(e[:, 0], 0.9):.1e} m; psi drift median {np.median(drift):.3f} "
            f"rad (p90 {np.quantile(drift, 0.9):.3f})"
        )
        return strict.mean()

    idx_pin = list(range(N_PIN))
    t_pin = rounds(lambda k: dls(seeds[k], X_all[k]), idx_pin)
    out_pin = [dls(seeds[k], X_all[k]) for k in idx_pin]
    print("\n== baselines on the same targets ==")
    baseline_stats("pinocchio DLS (lambda 1e-10, tol 1e-10, warm)", [o[0] for o in out_pin],
                   [o[2] for o in out_pin], idx_pin, t_pin)  # fmt: skip
    print(f"    iterations median {np.median([o[1] for o in out_pin]):.0f}")

    # ------------------------------------------------------------ pybullet
    import pybullet as pb

    cid = pb.connect(pb.DIRECT)
    body = pb.loadURDF(str(model.iiwa_urdf_path()), useFixedBase=True, physicsClientId=cid)
    X_G7 = geometry.inverse(model.X_7G)

    X7_all = X_all @ X_G7
    pb_pos = [X7[:3, 3].tolist() for X7 in X7_all]
    pb_quat = geometry.matrix_to_quat_xyzw(X7_all[:, :3, :3]).tolist()
    seeds_list = seeds.tolist()

    def pb_reset(k):
        for j in range(7):
            pb.resetJointState(body, j, seeds_list[k][j], physicsClientId=cid)

    def pb_ik(k, **kw):
        return pb.calculateInverseKinematics(
            body, 6, pb_pos[k], pb_quat[k], physicsClientId=cid, **kw
        )

    def pb_rounds(idx, n_rounds, **kw):
        """IK call timed alone (the warm-start joint reset is done, untimed, before each)."""
        meds = []
        for _ in range(n_rounds):
            ts = np.empty(len(idx))
            for i, k in enumerate(idx):
                pb_reset(k)
                t0 = time.perf_counter()
                pb_ik(k, **kw)
                ts[i] = time.perf_counter() - t0
            meds.append(float(np.median(ts)))
        return 1e6 * min(meds), 1e6 * max(meds)

    def pb_solve(k, **kw):
        pb_reset(k)
        return pb_ik(k, **kw)

    idx_pb = list(range(N_PB))
    t_pb = pb_rounds(idx_pb, ROUNDS)
    t_reset = rounds(pb_reset, idx_pb)
    q_pb = [pb_solve(k) for k in idx_pb]
    baseline_stats("pybullet calculateInverseKinematics (defaults, warm)", q_pb,
                   None, idx_pb, t_pb)  # fmt: skip
    print(f"    (+ {t_reset[0]:.1f} us for the 7 resetJointState calls of the warm start)")
    acc = {"maxNumIterations": 1000, "residualThreshold": 1e-12}
    idx_acc = list(range(N_PB_ACC))
    t_pb_acc = pb_rounds(idx_acc, 1, **acc)
    q_acc = [pb_solve(k, **acc) for k in idx_acc]
    baseline_stats("pybullet (maxNumIterations 1000, residual 1e-12)", q_acc, None,
                   idx_acc, t_pb_acc)  # fmt: skip
    pb.disconnect(cid)

    # ------------------------------------------------------------ transform lock
    q14 = np.zeros(14)
    R_down = np.diag([1.0, -1.0, -1.0])
    for arm, x, ps in ((model.LEFT, -0.175, 0.5), (model.RIGHT, 0.175, 0.8)):
        X_WG = geometry.make_transform(R_down, [x, 0.6, 0.2])
        r = ik.ik_nearest(geometry.inverse(model.X_WB[arm]) @ X_WG, ps, np.zeros(7))
        q14[7 * arm : 7 * arm + 7] = r.q
    lock = TransformLock(model.LEFT)
    lock.engage(q14)
    X0 = model.X_WL0 @ ik.fk(q14[:7])[0]
    path = []
    for k in range(1000):
        X = X0.copy()
        a = 2 * math.pi * k / 1000
        X[:3, 3] += [0.05 * math.sin(a), 0.05 * (1 - math.cos(a)), 0.03 * math.sin(2 * a)]
        X[:3, :3] = X0[:3, :3] @ geometry.so3_exp([0.0, 0.0, 0.2 * math.sin(a)])
        path.append(X)
    steps = []
    t_lock = rounds(lambda X: steps.append(lock.step(X, 0.5)), path)
    n_ok = sum(s.ok for s in steps)
    e_lock = max(lock.lock_error(s.q14)[0] for s in steps)
    print("\n== transform lock, both arms (1,000-step path, 3 rounds) ==")
    print(
        f"locked step (ctrl IK + sub IK + FK checks + lock check) {fmt(t_lock)}; "
        f"accepted {n_ok}/{len(steps)}, max lock error {e_lock:.1e} m"
    )

    # ------------------------------------------------------------ summary
    print("\n== summary (goals: <= 20 us, >= 250k/s, <= 100 us; >= 4x vs pinocchio) ==")
    print(f"analytic single solve (public ik_nearest)  {t_api[0]:.1f} us")
    print(
        f"analytic batched                            {batch_rate[10_000] / 1e3:.0f} k/s "
        f"(N=10k), {batch_rate[100_000] / 1e3:.0f} k/s (N=100k)"
    )
    print(f"locked bimanual step                        {t_lock[0]:.1f} us")
    print(f"ratio pinocchio DLS / analytic              {t_pin[0] / t_api[0]:.1f}x")
    print(f"ratio pybullet default / analytic           {t_pb[0] / t_api[0]:.1f}x")
    print(f"ratio pybullet accurate / analytic          {t_pb_acc[0] / t_api[0]:.0f}x")


if __name__ == "__main__":
    main()
