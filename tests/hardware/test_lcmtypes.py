"""The generated types are Drake's: regenerating gives the committed files, and the
fingerprints equal the hash LCM defines over Drake's field lists (computed here independently
of lcm-gen, from the struct definitions in RobotLocomotion/drake lcmtypes/)."""

from __future__ import annotations

import struct
import subprocess
import sys

import numpy as np
import pytest

from worker.hardware import protocol as proto
from worker.hardware.lcmtypes import generate
from worker.hardware.lcmtypes.drake import (
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_iiwa_status_telemetry,
    lcmt_schunk_wsg_command,
    lcmt_schunk_wsg_status,
)

N = "num_joints"
# Drake's definitions as (member, type, dimensions), in declaration order.
DRAKE = {
    lcmt_iiwa_command: [
        ("utime", "int64_t", ()),
        ("num_joints", "int32_t", ()),
        ("joint_position", "double", (N,)),
        ("num_torques", "int32_t", ()),
        ("joint_torque", "double", ("num_torques",)),
    ],
    lcmt_iiwa_status: [
        ("utime", "int64_t", ()),
        ("num_joints", "int32_t", ()),
        *[
            (name, "double", (N,))
            for name in (
                "joint_position_measured",
                "joint_velocity_estimated",
                "joint_position_commanded",
                "joint_position_ipo",
                "joint_torque_measured",
                "joint_torque_commanded",
                "joint_torque_external",
            )
        ],
    ],
    lcmt_iiwa_status_telemetry: [
        ("host_utime", "int64_t", ()),
        ("iiwa_utime", "int64_t", ()),
        ("estimated_diff", "int64_t", ()),
    ],
    lcmt_schunk_wsg_command: [
        ("utime", "int64_t", ()),
        ("target_position_mm", "double", ()),
        ("force", "double", ()),
    ],
    lcmt_schunk_wsg_status: [
        ("utime", "int64_t", ()),
        ("actual_position_mm", "double", ()),
        ("actual_force", "double", ()),
        ("actual_speed_mm_per_s", "double", ()),
    ],
}


def _s64(v: int) -> int:
    v &= (1 << 64) - 1
    return v - (1 << 64) if v >> 63 else v


def _update(v: int, c: int) -> int:
    return _s64(((v << 8) ^ (v >> 55)) + c)  # int64 arithmetic shift, as lcmgen.c


def _update_str(v: int, s: str) -> int:
    v = _update(v, len(s))
    for ch in s.encode():
        v = _update(v, ch)
    return v


def lcm_fingerprint(members: list[tuple[str, str, tuple[str, ...]]]) -> int:
    """LCM's struct hash (lcmgen.c lcm_struct_hash), then the rotate-left-1 of the wire's
    packed fingerprint (no nested types here)."""
    v = 0x12345678
    for name, typ, dims in members:
        v = _update_str(v, name)
        v = _update_str(v, typ)  # primitive member: its type is hashed too
        v = _update(v, len(dims))
        for d in dims:
            v = _update(v, 0 if d.isdigit() else 1)  # LCM_CONST / LCM_VAR
            v = _update_str(v, d)
    v &= (1 << 64) - 1
    return ((v << 1) & ((1 << 64) - 1)) + (v >> 63)


@pytest.mark.parametrize("msg_type", list(DRAKE), ids=lambda t: t.__name__)
def test_fingerprint_is_drakes(msg_type: type) -> None:
    expected = lcm_fingerprint(DRAKE[msg_type])
    assert msg_type._get_packed_fingerprint() == struct.pack(">Q", expected)
    assert msg_type().encode()[:8] == struct.pack(">Q", expected)  # what goes on the wire
    assert list(msg_type.__slots__) == [m[0] for m in DRAKE[msg_type]]


def test_known_fingerprint_of_iiwa_command() -> None:
    """The hash above, pinned on the struct hash lcm-gen 1.5.3 writes for the command."""
    base = 0x6EE3E3B9C640A99A
    assert lcm_fingerprint(DRAKE[lcmt_iiwa_command]) == ((base << 1) & (2**64 - 1)) + (base >> 63)


def test_wire_sizes() -> None:
    """7 joints: a position command is 80 bytes, a status 412 (docs/specs/drake_lcm.md)."""
    q = np.zeros(7)
    assert len(proto.iiwa_command(1, q).encode()) == 80
    assert len(proto.iiwa_status(1, q, q, q, q).encode()) == 412


def test_regenerating_gives_the_committed_files(tmp_path) -> None:
    fresh = generate.generate(tmp_path)
    assert fresh == generate.committed()
    assert sorted(fresh) == [
        "__init__.py",
        *sorted(f"{t.__name__}.py" for t in DRAKE),
    ]
    check = [sys.executable, "-m", "worker.hardware.lcmtypes.generate", "--check"]
    assert subprocess.run(check, capture_output=True).returncode == 0
