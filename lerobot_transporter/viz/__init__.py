"""Visualisation of Transporter pick and place Q-maps (rerun recordings and PNG panels).

* ``qmaps``: pure functions turning a ``TransporterPolicy`` and an observation batch into
  pick / place Q-maps (``QMaps``), and actions into pixels + yaw (``action_to_pixels``);
* ``rerun_log``: ``QMapLogger``, which writes one decision step at a time to rerun (entity
  paths documented there and in the README);
* ``wrapper``: ``RerunLoggingWrapper``, a gymnasium wrapper logging during evaluation
  (off unless ``LEROBOT_TRANSPORTER_RERUN`` is set);
* ``export``: static PNG panels like the paper's Q-map figure.

Nothing here imports rerun, torch or cv2 at package import time.
"""
