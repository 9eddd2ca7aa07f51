import pytest

from flightstack.mission.scenarios import thesis_flights
from flightstack.params import VehicleParams


@pytest.fixture(scope="session")
def flights():
    """The thesis's runs as planned trajectories (spiral4, spiral6, linear63_40), planned once."""
    return thesis_flights(VehicleParams())
