"""Links: MAVLink to the simulator (HIL) and, later, to the ground station."""
