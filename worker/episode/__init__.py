"""One episode loop for every way an episode is made: an intent source (scripted stream, live
teleop, replayed or perturbed joint commands, a policy) -> the commander (IK / transform lock /
pass-through) -> a `Robot` (the simulated arms; hardware next), with one recorder producing
the one `worker.data.episode.Episode`.

- intent.py: `Intent`, `JointIntent`
- stream.py: `TeleopStream`, a planned stream of intents
- sources.py: the `IntentSource` interface with its `TickContext`; `StreamSource`,
  `JointCommandSource`
- live.py: `LiveSource`, the operator's intent as rate-limited references
- commander.py: `Commander` (intent -> joint command), `CommandResult`
- robot.py: `Robot` (ABC), `SimRobot`
- recorder.py: `Recorder` (knots, stream rows, lock intervals and errors -> Episode)
- loop.py: `EpisodeLoop` (`tick`, `run`)
"""
