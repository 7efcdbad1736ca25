"""Example planner nodes written without this project\x27s code, with their specs."""
