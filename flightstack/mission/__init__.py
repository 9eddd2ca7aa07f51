"""Missions: waypoint files and the named scenarios; later the mission logic."""
