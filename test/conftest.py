"""Workspace-level test set-up: DDS on loopback only, a domain id of our own."""

from __future__ import annotations

import os
import random

# Set before anything can start DDS: discovery stays on this machine, and
# parallel runs never see each other.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
