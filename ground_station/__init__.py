"""ground_station: the operator's tool (missions, commands, telemetry logs and plots)."""
