"""Browser teleoperation and replay with viser.

session.py (control API + 100 Hz thread over worker.episode's loop),
viser_ui.py (GUI bound to the control API), scene_mirror.py (PyBullet world -> viser scene),
camera_feed.py (panel images from a helper process), replay.py (episodes and evaluation
trials). The jobs are in worker/jobs/teleop.py.
"""
