"""Bimanual iiwa 14 kinematics: model, FK, stereographic-SEW analytic IK, transform locking."""
