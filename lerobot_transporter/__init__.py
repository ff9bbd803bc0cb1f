"""lerobot-transporter: Transporter Networks and the Ravens benchmark for LeRobot.

Importing this package is light: no pybullet and no torch are imported here.
"""

__version__ = "0.1.0"
