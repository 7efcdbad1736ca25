"""Automatic tuning of the lateral planner's cost weights (paper eq. 7)."""
