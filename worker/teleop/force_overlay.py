"""The internal force on the box in a trial replay: the box tinted by the force at the shown
step, on the replay's green-to-red scale, with the value in the panel.

A trial record (worker/evaluation/record.py) holds per knot the internal force of the segment
ending there (`internal_force`, columns of worker/evaluation/internal_force.COLUMNS: the peak
|f_int| is column 1), NaN where the two grippers did not carry the box alone. The tint is a
translucent shell just larger than the box, a child of the box's frame in the mirror, so it
moves with the box; it is hidden where there is no force to show.
"""

from __future__ import annotations

import numpy as np

from worker.sim import layout

F_PEAK = 1  # column of the per-knot peak |f_int| in `internal_force`
F_MEAN = 0
SCALE_N = 20.0  # red at and beyond: about the fingers' slip limit at 16 N (internal_force.md)
SHELL = 1.04  # the tint's size relative to the box


def force_colour(f_n: float, scale: float = SCALE_N) -> tuple[int, int, int]:
    """Green at 0 N to red at `scale` and beyond (the replay's error scale)."""
    s = min(max(f_n / scale, 0.0), 1.0)
    g, r = np.array([40, 200, 80]), np.array([230, 40, 40])
    return tuple(int(x) for x in (g * (1 - s) + r * s).astype(np.uint8))


class ForceOverlay:
    """Binds a trial's internal force to the replay's box frame and panel."""

    def __init__(self, server, box_frame: str, internal_force: np.ndarray) -> None:  # noqa: ANN001
        self.f = np.asarray(internal_force, dtype=np.float64).reshape(len(internal_force), -1)
        dims = tuple(SHELL * x for x in layout.BOX_SIZE)
        self.shell = server.scene.add_box(
            f"{box_frame}/internal_force", color=force_colour(0.0), dimensions=dims,
            opacity=0.45, cast_shadow=False, receive_shadow=False, visible=False,
        )  # fmt: skip
        self.text = server.gui.add_markdown("internal force: —")

    def label(self, k: int) -> str:
        """The panel line at step k."""
        if k >= len(self.f) or not np.isfinite(self.f[k, F_PEAK]):
            return "internal force: — (the grippers do not carry the box alone)"
        return (f"internal force |f_int|: peak {self.f[k, F_PEAK]:.1f} N, "
                f"mean {self.f[k, F_MEAN]:.1f} N over the last knot")  # fmt: skip

    def show(self, k: int) -> None:
        ok = k < len(self.f) and bool(np.isfinite(self.f[k, F_PEAK]))
        self.shell.visible = ok
        if ok:
            self.shell.color = force_colour(float(self.f[k, F_PEAK]))
        self.text.content = self.label(k)
