"""The mode table: every (mode, event) pair either moves as documented or is refused with a reason."""

import itertools

import pytest

from flightstack.mission.commander import TRANSITIONS, Event, Mode, next_mode


@pytest.mark.parametrize("mode, event", list(itertools.product(Mode, Event)))
def test_every_pair_is_a_listed_transition_or_a_refusal_that_keeps_the_mode(mode, event):
    t = next_mode(mode, event)
    if (mode, event) in TRANSITIONS:
        assert t.accepted and t.mode is TRANSITIONS[(mode, event)]
        assert mode.value in t.reason and t.mode.value in t.reason
    else:
        assert not t.accepted and t.mode is mode and t.reason


def test_the_autostart_sequence_goes_from_the_ground_back_to_the_ground():
    mode = Mode.DISARMED
    for event, expected in [(Event.ARM, Mode.ARMED), (Event.START, Mode.TAKEOFF), (Event.TAKEOFF_DONE, Mode.HOLD),
                            (Event.START, Mode.MISSION), (Event.MISSION_DONE, Mode.HOLD), (Event.LAND, Mode.LAND),
                            (Event.TOUCHDOWN, Mode.DISARMED)]:
        t = next_mode(mode, event)
        assert t.accepted and t.mode is expected
        mode = t.mode


@pytest.mark.parametrize("mode", [m for m in Mode if m.airborne])
def test_a_flying_vehicle_cannot_be_disarmed_but_sensor_loss_stops_the_motors(mode):
    refused = next_mode(mode, Event.DISARM)
    assert not refused.accepted and "flying" in refused.reason
    assert next_mode(mode, Event.SENSOR_LOSS).mode is Mode.DISARMED


def test_takeoff_needs_arming_first():
    t = next_mode(Mode.DISARMED, Event.TAKEOFF)
    assert not t.accepted and "arm first" in t.reason
