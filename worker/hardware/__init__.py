"""The hardware connector: two iiwa 14 and two WSG 50 over Drake's LCM drivers (docs/HARDWARE.md).

`lcm_robot.LcmRobot` is the episode loop's `Robot` on real arms; `fake_driver` plays the drivers
over LCM with PyBullet behind them, for tests and dry runs; `session_log` reads a session's
EventLog back.
"""
