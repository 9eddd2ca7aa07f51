"""``gcs replay``: the page's data checked against independent sums, its command line's errors, and the page
itself in a headless browser (Debian's chromium, when installed).

The flight is synthetic and short: 4 s at 50 Hz, written with the vehicle's own encoders
(``flightstack/link/telemetry.py``) through ``TlogWriter`` as ``gcs fly`` records them, with attitudes
far from level so that a wrong frame convention shows by decimetres, not by millimetres.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess

import numpy as np
import pytest
from matplotlib.image import imread
from pymavlink.dialects.v20 import common as mavlink
from scipy.spatial.transform import Rotation

from flightstack.link import telemetry as tm
from flightstack.link.modes import custom_mode
from flightstack.messages import State
from flightstack.mission.commander import Mode
from flightstack.params import VehicleParams
from ground_station.cli import main as gcs
from ground_station.replay import (
    ReplayOutputError,
    TruthLogError,
    drawing_scale,
    nearest_frame,
    play_from_fragment,
    read_truth,
    replay_data,
    replay_html,
    time_from_fragment,
    write_replay,
)
from ground_station.telemetry import TlogWriter, read_flight_log
from sitl.server import LOG_COLUMNS
from tests.ground_station.test_telemetry import GCS, VEHICLE, WALL_T0_USEC, circle, known_error, reference_at

RATE_HZ, DURATION_S = 50, 4.0
ARM_M = VehicleParams().arm_length_m
HUBS_FLU = ARM_M * np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
"""rotors 1..4 in body FLU, as docs/frames.md tabulates them"""
REFERENCE_GAP_S = (3.0, 3.6)
"""longer than the reader interpolates across (0.5 s)"""
T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
T_FRD_FLU = np.diag([1.0, -1.0, -1.0])
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
INSTALL = "apt-get update && apt-get install -y chromium"


def euler_at(t: float) -> np.ndarray:
    """The thesis's angles (phi, theta, psi) [rad] of R_enu_flu = Rx(phi) Ry(theta) Rz(psi): tilts to 0.6 rad,
    a full turn of yaw."""
    return np.array([0.6 * math.sin(1.7 * t), -0.5 * math.cos(1.1 * t), -3.0 + 1.5 * t])


def write_flight(path) -> None:
    """The vehicle's telemetry of a 4 s circle as ``gcs fly`` records it: heartbeats at 1 Hz (disarmed, then
    takeoff announced at 0.5 s and seen at 1 s, mission from 2 s), MISSION_CURRENT (item 0, 1 from 1.5 s,
    2 from 2.5 s), positions, references (none in ``REFERENCE_GAP_S``) and attitudes at 50 Hz."""
    vehicle = mavlink.MAVLink(None, srcSystem=VEHICLE, srcComponent=1)
    armed = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    beats = {0: (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.DISARMED), 1: (armed, Mode.TAKEOFF),
             2: (armed, Mode.MISSION), 3: (armed, Mode.MISSION)}
    with TlogWriter(path, system_id=GCS) as log:
        def send(msg, t):
            msg.pack(vehicle)
            log.write(msg, WALL_T0_USEC + round(t * 1e6))

        for k in range(round(DURATION_S * RATE_HZ)):
            t, ms = k / RATE_HZ, k * 1000 // RATE_HZ
            pos, vel, _ = circle(t)
            state = State(time_usec=ms * 1000, pos=pos + known_error(t), vel=vel, euler=euler_at(t),
                          euler_rate=np.zeros(3), body_rate=np.zeros(3))
            send(tm.local_position_ned(ms, state), t)
            if not REFERENCE_GAP_S[0] <= t < REFERENCE_GAP_S[1]:
                send(tm.position_target_local_ned(ms, reference_at(t)), t)
            send(tm.attitude(ms, state), t)
            if k % RATE_HZ == 0:
                base, mode = beats[k // RATE_HZ]
                send(tm.heartbeat(base, custom_mode(mode), mavlink.MAV_STATE_ACTIVE), t)
            if k % (RATE_HZ // 2) == 0:
                send(mavlink.MAVLink_mission_current_message(0 if t < 1.5 else 1 if t < 2.5 else 2, 3), t)
            if k == RATE_HZ // 2:
                for chunk in tm.statustext(mavlink.MAV_SEVERITY_INFO, "takeoff: armed -> takeoff"):
                    send(chunk, t)


def write_truth(path, *, cut_short: bool = True) -> None:
    """A truth log as ``sitl serve --log`` writes it, at 250 Hz, 1 cm east of the flown path; its last row
    cut short (a run still going)."""
    lines = [LOG_COLUMNS]
    width = len(LOG_COLUMNS.split(","))
    for k in range(round(DURATION_S * 250)):
        t = k / 250
        x, y, z = circle(t)[0] + known_error(t) + np.array([0.01, 0.0, 0.0])
        lines.append(",".join([str(k * 4000), repr(float(x)), repr(float(y)), repr(float(z))] + ["0.0"] * 3 + ["1.0"]
                              + ["0.0"] * (width - 8)))
    text = "\n".join(lines) + "\n"
    path.write_text(text + ("123,4.5" if cut_short else ""))


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    folder = tmp_path_factory.mktemp("replay")
    tlog, truth = folder / "flight.tlog", folder / "truth.csv"
    write_flight(tlog)
    write_truth(truth)
    return tlog, truth


def page_data(page, element: str = "replay-data") -> dict:
    """A JSON element of the page (a path or its text): ``replay-data``, the frames its script plays, or
    ``replay-scene-figure`` and ``replay-timeline-figure``, the figures."""
    text = page if isinstance(page, str) else page.read_text(encoding="utf-8")
    return json.loads(re.search(rf'<script type="application/json" id="{element}">(.*?)</script>', text, re.DOTALL)[1])


def placed(data: dict, name: str, k: int) -> np.ndarray:
    """The page's sum for a stroke of frame ``k``, done here as its script does it: pos + R p."""
    pts = np.array([[np.nan if v is None else v for v in p] for p in data["shape"][name]])
    return np.array(data["pos"][k]) + pts @ np.array(data["R"][k]).reshape(3, 3).T


# ----------------------------------------------------------------------------- the page's data


@pytest.mark.timeout(60)
def test_rotor_hubs_are_the_arm_ends_rotated_by_the_logged_attitude(flight, tmp_path):
    log = read_flight_log(flight[0])
    data = replay_data(log, fps=10)
    assert data.scale == 1.0 and data.arm_length_m == ARM_M  # a 5 m scene: true size
    out = write_replay(log, tmp_path / "r.html", fps=10)
    page = page_data(out)
    assert len(page["t"]) == data.frame_time_s.size
    for k, t in enumerate(data.frame_time_s):
        # the thesis's angles as written, through scipy: R_enu_flu = Rx Ry Rz, intrinsic x, y', z''
        R_thesis = Rotation.from_euler("XYZ", euler_at(t)).as_matrix()
        # the MAVLink angles as logged (float32), through scipy: R_ned_frd = Rz(yaw) Ry(pitch) Rx(roll)
        roll, pitch, yaw = log.attitude_rpy_rad[np.searchsorted(log.attitude_time_s, t)]
        R_mavlink = T_ENU_NED @ Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix() @ T_FRD_FLU
        for R in (R_thesis, R_mavlink):
            expected = data.pos_enu_m[k] + HUBS_FLU @ R.T
            np.testing.assert_allclose(data.vehicle(k)["hubs"], expected, atol=2e-6)
            np.testing.assert_allclose(placed(page, "hubs", k), expected, atol=2e-5)  # the page rounds to 1e-5 m
        drawn = data.vehicle(k)
        np.testing.assert_allclose(drawn["arms"][[0, 1, 4]], drawn["hubs"][[0, 1, 3]], atol=1e-12)
        np.testing.assert_allclose(drawn["nose"], [data.pos_enu_m[k], drawn["hubs"][2]], atol=1e-12)
        # each rotor disc: around its hub, in the plane normal to the body's z axis
        discs = drawn["rotors"][np.isfinite(drawn["rotors"][:, 0])].reshape(4, -1, 3) - drawn["hubs"][:, None]
        np.testing.assert_allclose(np.linalg.norm(discs, axis=2), 0.4 * ARM_M, atol=1e-9)
        np.testing.assert_allclose(discs @ R_thesis[:, 2], 0.0, atol=2e-6)
    level = data.pos_enu_m[:, None] + HUBS_FLU
    tilted = np.array([data.vehicle(k)["hubs"] for k in range(data.frame_time_s.size)])
    assert np.abs(tilted - level).max() > 0.4  # attitudes far from level: a convention slip would show


@pytest.mark.timeout(60)
def test_the_error_at_the_cursor_is_flown_minus_reference_there(flight, tmp_path):
    log = read_flight_log(flight[0])
    data = replay_data(log)
    page = page_data(write_replay(log, tmp_path / "r.html"))
    in_gap = (data.frame_time_s >= REFERENCE_GAP_S[0]) & (data.frame_time_s < REFERENCE_GAP_S[1])
    assert in_gap.sum() >= 5
    for k, t in enumerate(data.frame_time_s):
        pos = np.array(page["pos"][k])
        if in_gap[k]:
            assert page["ref"][k] is None and page["errCm"][k] is None and math.isnan(data.error_m[k])
            continue
        expected = float(np.linalg.norm(known_error(t)))  # |flown - reference| as written
        assert data.error_m[k] == pytest.approx(expected, abs=1e-6)
        assert page["errCm"][k] == pytest.approx(100 * np.linalg.norm(pos - np.array(page["ref"][k])), abs=0.02)
        assert page["errCm"][k] == pytest.approx(100 * expected, abs=0.006)


@pytest.mark.timeout(60)
def test_frames_modes_items_and_messages(flight):
    log = read_flight_log(flight[0])
    data = replay_data(log)  # 20 frames per second of flight
    t = data.frame_time_s
    assert t[0] == log.time_s[0] and t[-1] == log.time_s[-1] and np.all(np.diff(t) > 0)
    assert np.isin(t, log.time_s).all()  # logged samples, not interpolated
    assert abs(t.size - DURATION_S * 20) <= 1 and np.diff(t).max() <= 0.06 + 1e-9
    assert abs(replay_data(log, fps=10).frame_time_s.size - DURATION_S * 10) <= 1
    with pytest.raises(ValueError, match="fps"):
        replay_data(log, fps=0.5)
    # takeoff from the vehicle's announcement at 0.5 s (the heartbeat shows it at 1 s), mission from its heartbeat
    assert data.modes == ((0.0, "disarmed"), (0.5, "takeoff"), (2.0, "mission"))
    assert data.items == ((0.0, 0), (1.5, 1), (2.5, 2))
    for k, tk in enumerate(t):
        assert data.modes[data.mode_index[k]][1] == ("disarmed" if tk < 0.5 else "takeoff" if tk < 2 else "mission")
        assert data.item[k] == (0 if tk < 1.5 else 1 if tk < 2.5 else 2)
        assert data.status_index[k] == (-1 if tk < 0.5 else 0)
    assert data.status == ((0.5, mavlink.MAV_SEVERITY_INFO, "takeoff: armed -> takeoff"),)


@pytest.mark.timeout(30)
def test_the_address_picks_the_nearest_frame():
    frames = np.array([0.0, 0.05, 0.1, 0.2, 1.0])
    assert time_from_fragment("#t=12.5") == 12.5
    assert time_from_fragment("t=3") == 3.0 and time_from_fragment("#speed=2&t=.25") == 0.25
    assert time_from_fragment("#t=1e1") == 10.0 and time_from_fragment("#t=-2") == -2.0
    for bad in ("", "#", "#t=", "#t=abc", "#t=nan", "#t=inf", "#t=0x10", "#time=3", "#t"):
        assert time_from_fragment(bad) is None, bad
    cases = {0.0: 0, 0.07: 1, 0.08: 2, 0.15: 2, 0.1500001: 3, 0.6: 3, 0.61: 4, 1.0: 4, 99.0: 4, -5.0: 0}
    for t, k in cases.items():  # the nearest; exactly between two (0.15, 0.6), the earlier
        assert nearest_frame(frames, t) == k, t
    assert nearest_frame(frames, math.nan) == 0


@pytest.mark.timeout(30)
def test_the_address_can_ask_the_page_to_play():
    assert play_from_fragment("#t=12.5&play") == 1.0 and play_from_fragment("#play=5&t=1") == 5.0
    assert play_from_fragment("#t=3&play=0.5") == 0.5 and play_from_fragment("play=10") == 10.0
    for none in ("", "#t=3", "#play=3", "#play=", "#play=0x5", "#play=5x", "#play=-1", "#play=nan", "#player"):
        assert play_from_fragment(none) is None, none  # 3 is not an offered speed
    assert drawing_scale(5.0, ARM_M) == 1.0 and drawing_scale(10.0, ARM_M) == 2.0
    assert drawing_scale(100.0, ARM_M) == 20.0 and drawing_scale(1000.0, ARM_M) == 200.0


@pytest.mark.timeout(60)
def test_the_truth_is_a_third_path(flight):
    log, truth = read_flight_log(flight[0]), read_truth(flight[1])
    assert truth.time_s.size == DURATION_S * 250  # the row cut short left out
    data = replay_data(log, truth)
    np.testing.assert_allclose(data.truth_pos_enu_m - data.pos_enu_m, [[0.01, 0.0, 0.0]] * data.frame_time_s.size,
                               atol=1e-5)  # the rows of the frames' times (float32 positions in the tlog)
    traces = page_data(replay_html(data), "replay-scene-figure")["data"]
    assert [tr["name"] for tr in traces][:3] == ["reference", "flown", "truth (simulator)"]
    assert traces[-1]["name"] == "truth now"
    np.testing.assert_allclose(np.array([traces[2][axis] for axis in "xyz"]).T, data.truth_pos_enu_m, atol=1e-4)
    assert replay_data(log).truth_pos_enu_m is None


# ----------------------------------------------------------------------------- the command line


@pytest.mark.timeout(60)
def test_gcs_replay_writes_one_offline_page(flight, tmp_path, capsys):
    tlog, truth = flight
    out = tmp_path / "replay.html"
    assert gcs(["replay", str(tlog), "--truth", str(truth), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    page = out.read_text(encoding="utf-8")
    assert not re.search(r"<(script|link)[^>]*\b(src|href)=", page)  # everything inlined: it opens offline
    assert "plotly.js v" in page[:20_000] and 4_000_000 < len(page) < 7_000_000
    assert [p.name for p in tmp_path.iterdir()] == ["replay.html"]
    umask = os.umask(0)
    os.umask(umask)
    assert oct(out.stat().st_mode & 0o777) == oct(0o666 & ~umask)  # as any file it writes, not 0600
    assert gcs(["replay", str(tlog)]) == 0  # default: beside the log, named after it
    assert (tlog.parent / "flight_replay.html").is_file()


@pytest.mark.timeout(60)
def test_bad_input_exits_2_and_writes_nothing(flight, tmp_path, capsys, monkeypatch):
    tlog = flight[0]
    out = tmp_path / "replay.html"
    positionless = tmp_path / "beats.tlog"
    with TlogWriter(positionless) as log:
        log.write(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    no_truth = tmp_path / "bad.csv"
    no_truth.write_text("time_usec,x,y\n1,2,3\n")
    cases = [
        (["replay", str(tmp_path / "missing.tlog"), "--out", str(out)], "does not exist"),
        (["replay", str(positionless), "--out", str(out)], "no LOCAL_POSITION_NED"),
        (["replay", str(tlog), "--out", str(tmp_path / "no" / "r.html")], "does not exist"),
        (["replay", str(tlog), "--out", str(tmp_path)], "is a folder"),
        (["replay", str(tlog), "--out", str(positionless / "r.html")], "does not exist"),
        (["replay", str(tlog), "--truth", str(tmp_path / "none.csv"), "--out", str(out)], "truth log"),
        (["replay", str(tlog), "--truth", str(no_truth), "--out", str(out)], "no column z, qw"),
        (["replay", str(tlog), "--fps", "100", "--out", str(out)], "fps"),
    ]
    for argv, said in cases:
        assert gcs(argv) == 2, argv
        assert said in capsys.readouterr().err, argv
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "beats.tlog"]
    # a write that fails half-way leaves the page that was there, and no temporary file
    out.write_text("the previous page")

    def failing_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(ReplayOutputError, match="No space left"):
        write_replay(read_flight_log(tlog), out)
    assert out.read_text() == "the previous page"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "beats.tlog", "replay.html"]
    with pytest.raises(TruthLogError, match="no complete row"):
        no_truth.write_text(LOG_COLUMNS + "\n1,2")
        read_truth(no_truth)


# ----------------------------------------------------------------------------- in a browser


def run_browser(url: str, profile, png=None) -> tuple[str, str]:
    """Headless chromium: its DOM once the page has run for 3 s of the browser's virtual time, and a screenshot of
    ``url`` to ``png`` when given (not while the page plays: the screenshot then waits for it to end); (DOM, log).
    At most 60 s; the browser and everything it started are killed if it is still running then."""
    cmd = [BROWSER, "--headless", "--disable-gpu", "--enable-unsafe-swiftshader", "--no-sandbox",
           "--enable-logging=stderr", "--v=0", f"--user-data-dir={profile}", "--window-size=1280,900",
           "--force-device-scale-factor=1", "--hide-scrollbars", "--virtual-time-budget=3000", "--no-first-run",
           *([f"--screenshot={png}"] if png is not None else []), "--dump-dom", url]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        dom, log = proc.communicate(timeout=60)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # its renderer and GPU processes too
        except ProcessLookupError:
            pass
        proc.wait()
    return dom, log


def body_attributes(dom: str) -> dict[str, str]:
    body = re.search(r"<body([^>]*)>", dom)
    assert body, dom[-2000:]
    return {k: v.replace("&quot;", '"') for k, v in re.findall(r'([\w-]+)="([^"]*)"', body[1])}


@pytest.mark.timeout(180)
@pytest.mark.skipif(BROWSER is None, reason=f"no chromium to load the page headless: install it with `{INSTALL}`")
def test_the_page_draws_without_errors_and_moves_the_vehicle(flight, tmp_path):
    log = read_flight_log(flight[0])
    data = replay_data(log)
    page = write_replay(log, tmp_path / "replay.html")
    shots = {}
    for name, t in (("a", 0.7), ("b", 3.6)):
        png = tmp_path / f"{name}.png"
        dom, console = run_browser(f"{page.as_uri()}#t={t}", tmp_path / f"profile-{name}", png)
        assert "Uncaught" not in console, console[-3000:]
        attrs = body_attributes(dom)
        assert "data-replay-error" not in attrs, attrs
        assert attrs.get("data-replay-ready") == "1", (attrs, console[-3000:])
        k = nearest_frame(data.frame_time_s, t)
        assert int(attrs["data-replay-frame"]) == k
        np.testing.assert_allclose(np.array(json.loads(attrs["data-replay-hubs"])).T, data.vehicle(k)["hubs"],
                                   atol=2e-5)  # the script drew what Python computes
        left, top, width, height = (round(v) for v in json.loads(attrs["data-replay-scene"]))
        pixels = imread(png)
        assert pixels.shape[:2] == (900, 1280)
        shots[name] = pixels[top:top + height, left:left + width, :3]
        assert len(np.unique(shots[name].reshape(-1, 3), axis=0)) > 50  # a drawn scene, not a blank canvas
    changed = np.any(np.abs(shots["a"] - shots["b"]) > 0.1, axis=2)
    assert changed.sum() > 100  # the vehicle moved (and turned) in the scene


@pytest.mark.timeout(180)
@pytest.mark.skipif(BROWSER is None, reason=f"no chromium to load the page headless: install it with `{INSTALL}`")
def test_the_page_plays(flight, tmp_path):
    """``#t=0.5&play`` starts playing at 1x: after the browser's 3 s of virtual time the page shows a moment
    seconds later (or the last one, where playing stops), drawn where Python puts the vehicle then."""
    log = read_flight_log(flight[0])
    data = replay_data(log)
    page = write_replay(log, tmp_path / "replay.html")
    dom, console = run_browser(f"{page.as_uri()}#t=0.5&play", tmp_path / "profile")
    assert "Uncaught" not in console, console[-3000:]
    attrs = body_attributes(dom)
    assert "data-replay-error" not in attrs and attrs.get("data-replay-ready") == "1", (attrs, console[-3000:])
    shown = float(attrs["data-replay-t"])
    assert shown >= 2.0, attrs  # it moved on by 1.5 s or more of the 3 s the browser let pass
    assert shown <= data.frame_time_s[-1]
