"""flightstack: the vehicle side of a discrete-time quadcopter flight stack."""

__version__ = "0.1.0"
