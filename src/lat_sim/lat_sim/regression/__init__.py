"""Bag-based regression tests, like openpilot's process replay (design section 1).

- ``goldens``: the planner node's outputs on the raw topics of each sample bag
  (played with ``lat_sim.ros.play``), checked against ``bags/goldens/`` to
  1e-9 or regenerated (``python -m lat_sim.regression.goldens [--regenerate]``).
"""
