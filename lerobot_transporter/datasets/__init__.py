"""Ravens demonstrations as LeRobot v3 datasets.

* ``features``: the feature dict and frames (pure: numpy + schema only).
* ``writer``: ``DemoWriter`` (open/resume with a schema check, add episodes, atomic commit;
  shared by the oracle and teleop recorders).
* ``recorder``: the oracle recorder (seeds, workers, shards, merge).
* ``card`` / ``push``: dataset card and LeRobot's ``push_to_hub``.

Importing this package imports neither pybullet nor torch.
"""
