"""The robot's on-board software: everything that decides motion from images and the believed
calibration (projective geometry and the pinhole camera, tasks, control laws, the operation spec, the
executor's closed loop, the eye-in-hand approach, the site protocol it holds).

It imports ``tracking`` and nothing of ``sim`` or ``app``; it never knows of MuJoCo or reads the truth.
"""
