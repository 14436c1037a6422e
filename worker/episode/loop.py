"""The episode loop: intent source -> commander -> robot, with the recorder beside it.

One tick: take the knot if one is due (recorder), ask the source for its intent, command it
(IK / lock / pass-through), let the source see the result, record the tick, and run the robot
for one tick period with the command. The real-time teleop thread calls `tick` once per
period; scripted and replayed sources `run` to their end. Commander and recorder outlive a
source, so one episode can chain several (the demonstrator's push strokes, then the pick).
"""

from __future__ import annotations

from worker.episode.commander import Commander, CommandResult
from worker.episode.recorder import Recorder
from worker.episode.robot import Robot
from worker.episode.sources import IntentSource, TickContext


class EpisodeLoop:
    def __init__(self, robot: Robot, commander: Commander, tick_s: float) -> None:
        self.robot = robot
        self.commander = commander
        self.tick_s = tick_s
        self.recorder: Recorder | None = None

    def start_recording(self, recorder: Recorder) -> None:
        recorder.start(self.commander)
        self.recorder = recorder

    def stop_recording(self) -> Recorder:
        """Detach the recorder, its last window closed (`Recorder.episode` builds the episode)."""
        rec, self.recorder = self.recorder, None
        if rec is None:
            raise RuntimeError("not recording")
        rec.finish()
        return rec

    def tick(self, source: IntentSource) -> CommandResult | None:
        """One tick of `source`; None (nothing commanded) once the source is done."""
        if source.done:
            return None
        cmd, rec = self.commander, self.recorder
        obs = rec.knot(cmd.latch) if rec is not None else None
        intent = source.next(TickContext(self.robot.time, cmd.q, cmd.locked, cmd.control_arm, obs))
        result = cmd.command(intent)
        intent = source.applied(intent, result)
        if rec is not None:
            rec.tick(intent, result)
        self.robot.apply(result.command, self.tick_s)
        return result

    def run(self, source: IntentSource) -> None:
        """Tick until `source` is done."""
        while self.tick(source) is not None:
            pass
