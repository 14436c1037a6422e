"""`selftest`: imports the heavy stack and runs each piece once, reporting versions."""

from __future__ import annotations

import platform

from control.job_kinds import SelftestParams
from worker.jobs.context import JobContext


def run_selftest(ctx: JobContext, params: SelftestParams) -> dict:
    versions: dict[str, str] = {"python": platform.python_version()}
    checks: dict[str, object] = {}

    ctx.progress(0.05, "importing numpy")
    import numpy as np

    versions["numpy"] = np.__version__

    ctx.progress(0.15, "importing torch")
    import torch

    versions["torch"] = torch.__version__
    a = torch.arange(4.0).reshape(2, 2)
    checks["torch_matmul"] = (a @ a).tolist()
    checks["cuda"] = torch.cuda.is_available()

    ctx.progress(0.4, "importing pinocchio")
    import pinocchio as pin

    versions["pinocchio"] = pin.__version__

    ctx.progress(0.55, "importing pybullet")
    import pybullet as pb
    import pybullet_data

    client = pb.connect(pb.DIRECT)
    try:
        robot = pb.loadURDF(
            f"{pybullet_data.getDataPath()}/kuka_iiwa/model.urdf", physicsClientId=client
        )
        checks["iiwa_joints"] = pb.getNumJoints(robot, physicsClientId=client)
        versions["pybullet_api"] = str(pb.getAPIVersion(physicsClientId=client))
    finally:
        pb.disconnect(client)

    ctx.progress(0.75, "importing viser")
    import viser

    versions["viser"] = viser.__version__

    ctx.progress(0.9, "importing sqlalchemy, fastapi, plotly")
    import fastapi
    import plotly
    import sqlalchemy

    versions.update(
        sqlalchemy=sqlalchemy.__version__, fastapi=fastapi.__version__, plotly=plotly.__version__
    )
    return {"versions": versions, "checks": checks}
