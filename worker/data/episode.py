"""The one episode type: what the episode loop records, the store keeps and the pages show."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Episode:
    """One recorded episode (scripted demonstration, teleop recording, perturbed regeneration).

    data (policy rate, T samples at t = k / policy_hz; key -> array):
      actions (T, 16) float64   [q_left(7), q_right(7), grip_left, grip_right]; action k is the
                                command in force at t_{k+1} (absolute joint targets, rad; grip
                                0 open .. 1 closed)
      joints (T, 14) float64    measured joint angles at t_k
      prev_grip (T, 2) float64  gripper command in force at t_k
      box_pose (T, 7) float64   x y z qx qy qz qw of the box centre in W at t_k
      cam_front, cam_side, cam_wrist_left, cam_wrist_right (T, H, W, 3) uint8 (if rendered)
      teleop_p_WG (T, 2, 3), teleop_quat_WG (T, 2, 4) xyzw, teleop_psi (T, 2),
      teleop_lock (T,) bool, teleop_control_arm (T,) int8, teleop_grip (T, 2)
                                the teleop command of the tick that starts at t_k
    stream (teleop rate, N ticks): t (N,), p_WG (N, 2, 3), quat_WG (N, 2, 4), psi (N, 2),
      lock (N,), control_arm (N,), grip (N, 2), q_cmd (N, 14) joint commands from IK/lock,
      phase (N,) str
    attrs (JSON-able): seed, distribution, box_start {x, y, theta}, pushed,
      outcome {outcome: I..IV, reason, t_lift, t_placed, t_contact_lost},
      lock_intervals [[t_on, t_off], ...] (s), control_arm, policy_hz, teleop_hz, duration,
      ik_failures, lock_holds, cmd_lock_error_max {pos, rot} (FK of the commanded joints vs
      the latch, every locked tick), meas_lock_error {pos_max, rot_max, pos_mean, rot_mean}
      (measured tool frames vs the latch, 10 Hz while locked); scripted demonstrations add
      box_after_push, push_strokes and failures_by_phase {"phase:arm:STATUS": count}, teleop
      recordings add source = "teleop", perturbed ones perturbation {eta, alpha, arm, ...}.
    """

    data: dict[str, np.ndarray]
    stream: dict[str, np.ndarray]
    attrs: dict = field(default_factory=dict)

    @property
    def outcome(self) -> str:
        return self.attrs["outcome"]["outcome"]
