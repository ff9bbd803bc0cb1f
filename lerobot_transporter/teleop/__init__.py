"""Browser teleoperation: record human pick-and-place demonstrations into LeRobot datasets.

``session.TeleopSession`` is the episode state machine (no web code); ``server`` is the aiohttp
app serving ``static/index.html`` and a small JSON API; ``ravens-teleop``
(``lerobot_transporter.scripts.teleop``) starts it.
"""
