"""State estimation: what the controllers see instead of the truth."""
