"""The mode table: every (mode, event) pair either moves as documented or is refused with a reason."""

import itertools

import pytest

from flightstack.mission.commander import TRANSITIONS, Event, Mode, next_mode

D, A, T, H, MI, L, R = Mode.DISARMED, Mode.ARMED, Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.LAND, Mode.RTL
EXPECTED = {  # the flight rules, written out here from docs/running.md, not read from the implementation
    # (every test below checks next_mode against this, never against the table it reads)
    (D, Event.ARM): A, (A, Event.DISARM): D,
    (A, Event.TAKEOFF): T, (A, Event.START): T,  # a mission started on the ground takes off first
    (T, Event.TAKEOFF_DONE): H, (T, Event.HOLD): H, (T, Event.LAND): L, (T, Event.RTL): R,
    (H, Event.START): MI, (H, Event.HOLD): H, (H, Event.LAND): L, (H, Event.RTL): R,
    (MI, Event.START): MI, (MI, Event.MISSION_DONE): H, (MI, Event.HOLD): H, (MI, Event.LAND): L, (MI, Event.RTL): R,
    (L, Event.HOLD): H, (L, Event.LAND): L, (L, Event.TOUCHDOWN): D,
    (R, Event.HOLD): H, (R, Event.LAND): L, (R, Event.RTL): R, (R, Event.TOUCHDOWN): D,
    **{(mode, Event.REPOSITION): H for mode in (T, H, MI, L, R)},  # a hold at a new point, from every flying mode
    **{(mode, Event.SENSOR_LOSS): D for mode in Mode},  # motors stopped, whatever the mode
    **{(mode, Event.KILL): D for mode in Mode},  # the operator's emergency stop, whatever the mode
}


@pytest.mark.parametrize("mode, event", list(itertools.product(Mode, Event)))
def test_every_pair_moves_as_the_rules_say_or_is_refused_keeping_the_mode(mode, event):
    t = next_mode(mode, event)
    if (mode, event) in EXPECTED:
        assert t.accepted and t.mode is EXPECTED[(mode, event)]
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


def test_the_table_is_the_flight_rules_and_every_mode_can_reach_the_ground():
    assert dict(TRANSITIONS) == EXPECTED
    for start in Mode:  # without the sensor-loss shortcut, every mode still has a way down to disarmed
        seen, todo = {start}, [start]
        while todo:
            mode = todo.pop()
            for (m, event), after in EXPECTED.items():
                if m is mode and event not in (Event.SENSOR_LOSS, Event.KILL) and after not in seen:
                    seen.add(after)
                    todo.append(after)
        assert Mode.DISARMED in seen, start
    airborne_to_ground = {(m, e) for (m, e), after in EXPECTED.items() if m.airborne and not after.airborne}
    # no disarm in the air: only the touchdown, the failsafe and the emergency stop
    assert {e for _, e in airborne_to_ground} <= {Event.TOUCHDOWN, Event.SENSOR_LOSS, Event.KILL}


@pytest.mark.parametrize("mode, event", [(Mode.HOLD, Event.HOLD), (Mode.LAND, Event.LAND), (Mode.RTL, Event.RTL)])
def test_a_switch_to_the_mode_the_vehicle_is_in_is_accepted(mode, event):
    """A client repeats a mode switch whose answer it missed: PX4's Commander accepts it (the mode it is in)."""
    t = next_mode(mode, event)
    assert t.accepted and t.mode is mode


def test_hold_reposition_land_and_rtl_are_refused_on_the_ground_as_not_flying():
    for mode in (Mode.DISARMED, Mode.ARMED):
        for event in (Event.HOLD, Event.REPOSITION, Event.LAND, Event.RTL):
            t = next_mode(mode, event)
            assert not t.accepted and t.mode is mode and "not flying" in t.reason
