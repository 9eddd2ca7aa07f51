"""``gcs replay``: a flight's telemetry log as one self-contained HTML page that replays it in 3D.

The page (plotly, its JavaScript inlined: it opens offline) shows the vehicle at the cursor's
time, drawn as its arms and rotor discs at its attitude, the path flown (LOCAL_POSITION_NED),
the reference (POSITION_TARGET_LOCAL_NED) and, with a truth log (``sitl serve --log``), the
simulator's true path; a time slider, play/pause and a speed choice; a timeline of the modes
(HEARTBEAT) and mission items (MISSION_CURRENT) under the tracking error; the vehicle's
messages (STATUSTEXT) as links to their moments; and at the cursor the mode, the item and
the tracking error |flown - reference|. ``replay.html#t=12.5`` opens at the frame nearest
t = 12.5 s (``#t=12.5&play`` and ``&play=5`` start playing there, at 1x and 5x); moving the
slider or pausing writes the cursor's time into the address.

The data is the log as ``read_flight_log`` reads it (world ENU, SI, the vehicle's clock),
decimated to ``fps`` frames per second of flight: each frame is the logged position sample
nearest its time, with the reference matched to that sample, the ATTITUDE sample nearest it,
and the truth row nearest it. Nothing is interpolated: the page shows recorded values.

The vehicle is the one of ``flightstack/params.py`` (arm length l) with the rotors where
``docs/frames.md`` puts them in body FLU: 1 at (0, -l, 0), 2 at (0, +l, 0), 3 at (+l, 0, 0)
(the nose, drawn red), 4 at (-l, 0, 0). Its world points are ``pos + R_enu_flu @ p`` with
``R_enu_flu`` from MAVLink's roll, pitch, yaw (``flightstack.model.frames``), the same product
in Python (``vehicle_points``, for the first frame and the tests) and in the page's script.
It is drawn at true size unless that is under a tenth of the scene's largest extent (it would be
a few pixels across); then it is magnified by 2, 5, 10, ... and the legend says so.
"""

from __future__ import annotations

import html
import json
import math
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from flightstack.atomic_file import write_atomically
from flightstack.link.modes import vehicle_mode
from flightstack.model.frames import rotation_from_mavlink_rpy
from flightstack.params import VehicleParams
from ground_station.telemetry import FlightLog
from sitl.layout import rotor_geometry

__all__ = ["DEFAULT_FPS", "SPEEDS", "ReplayData", "ReplayOutputError", "TruthLog", "TruthLogError", "body_shape",
           "drawing_scale", "nearest_frame", "play_from_fragment", "read_truth", "replay_data", "replay_html",
           "time_from_fragment", "vehicle_points", "write_replay"]

DEFAULT_FPS = 20.0
"""frames per second of flight (the vehicle sends its position at 50 Hz)"""
MAX_FPS = 50.0
SPEEDS = (0.5, 1.0, 2.0, 5.0, 10.0)
"""the playback speeds the page offers (1x: the flight's own pace)"""
ROTOR_RADIUS_OF_ARM = 0.4
"""rotor disc radius as a share of the arm length (the thesis gives no propeller size; 0.11 m for l = 0.275 m)"""
ROTOR_CIRCLE_POINTS = 16
MIN_SPAN_OF_SCENE = 1 / 10
"""below this share of the scene's largest extent, the vehicle (2 l across) is drawn magnified"""
TRUTH_COLUMNS = ("time_usec", "x", "y", "z", "qw", "qx", "qy", "qz")
"""what the replay reads of the simulator's truth log (``sitl/server.py`` LOG_COLUMNS): time [us], position
world ENU [m], attitude quaternion body FLU -> world ENU"""
_TIME_FRAGMENT = re.compile(r"\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*")
_SPEED_FRAGMENT = re.compile(r"[0-9]+(\.[0-9]+)?")
_COLOURS = {"flown": "#1f77b4", "reference": "#222222", "truth": "#2ca02c", "arms": "#3a3a3a", "nose": "#d62728",
            "rotors": "#ff7f0e"}
_MODE_COLOURS = {"disarmed": "#bbbbbb", "armed": "#9edae5", "takeoff": "#aec7e8", "hold": "#ffbb78",
                 "mission": "#98df8a", "land": "#c5b0d5", "rtl": "#ff9896"}
_VEHICLE_TRACES = ("arms", "nose", "rotors", "hubs")


class ReplayOutputError(ValueError):
    """The page cannot be written where asked (missing folder, a folder in the way, not writable)."""


class TruthLogError(ValueError):
    """A truth log that is missing, unreadable, or without the columns the replay draws."""


# ----------------------------------------------------------------------------- the vehicle


def body_shape(arm_length_m: float, scale: float = 1.0) -> dict[str, np.ndarray]:
    """The vehicle's drawing in body FLU [m], ``scale`` times its size: (P, 3) arrays, NaN rows between strokes.

    ``hubs``: the four rotor axes in rotor order (the plant's, ``sitl/layout.rotor_geometry``; ``docs/frames.md``);
    ``arms``: rotor 1 to rotor 2, and the centre to rotor 4; ``nose``: the centre to rotor 3 (+x, forward); ``rotors``: each rotor's disc as a
    circle in the body's x-y plane, radius ``ROTOR_RADIUS_OF_ARM`` l.
    """
    arm = arm_length_m * scale
    hubs = rotor_geometry(replace(VehicleParams(), arm_length_m=arm))[0]  # the plant's layout, rotor order
    gap = np.full((1, 3), np.nan)
    centre = np.zeros((1, 3))
    a = np.linspace(0.0, 2.0 * math.pi, ROTOR_CIRCLE_POINTS + 1)
    disc = ROTOR_RADIUS_OF_ARM * arm * np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    rotors = np.vstack([np.vstack([hub + disc, gap]) for hub in hubs])[:-1]
    return {"arms": np.vstack([hubs[0], hubs[1], gap, centre, hubs[3]]), "nose": np.vstack([centre, hubs[2]]),
            "rotors": rotors, "hubs": hubs}


def vehicle_points(pos_enu_m, rotation_enu_flu, shape_flu: np.ndarray) -> np.ndarray:
    """World ENU points [m] of body-FLU points ``shape_flu`` (P, 3) of a vehicle at ``pos_enu_m`` with
    attitude ``rotation_enu_flu`` (R_world_body): ``pos + R @ p`` for each row (NaN rows stay NaN)."""
    return np.asarray(pos_enu_m, dtype=float) + np.asarray(shape_flu, dtype=float) @ np.asarray(rotation_enu_flu).T


def drawing_scale(extent_m: float, arm_length_m: float) -> float:
    """1 (true size) when the vehicle, 2 l across, spans at least ``MIN_SPAN_OF_SCENE`` of ``extent_m`` (the
    scene's largest extent [m]); else the least of 2, 5, 10, 20, 50, ... that makes it do so."""
    need = MIN_SPAN_OF_SCENE * extent_m / (2.0 * arm_length_m)
    if need <= 1.0:
        return 1.0
    decade = 10.0 ** math.floor(math.log10(need))
    return next(step * decade for step in (1.0, 2.0, 5.0, 10.0) if step * decade >= need)


# ----------------------------------------------------------------------------- times


def nearest_frame(frame_time_s, t: float) -> int:
    """Index of the frame nearest ``t`` [s] in the increasing ``frame_time_s``; of two equally near, the earlier.

    The page's script picks its frame by the same rule (``nearestFrame``)."""
    times = np.asarray(frame_time_s, dtype=float)
    if times.size == 0:
        raise ValueError("no frames")
    if not math.isfinite(t):
        return 0
    return int(_nearest_indices(times, np.array([float(t)]))[0])


def time_from_fragment(fragment: str) -> float | None:
    """The time [s] that an address's fragment names (``#t=12.5``, ``t=12.5&...``), None if it names none.

    The page's script reads ``location.hash`` by the same rule (``hashTime``): the first ``t=`` part whose
    value is a plain decimal number (an exponent allowed); anything else is ignored.
    """
    for part in fragment.removeprefix("#").split("&"):
        key, sep, value = part.partition("=")
        if key == "t" and sep and _TIME_FRAGMENT.fullmatch(value):
            return float(value)
    return None


def play_from_fragment(fragment: str) -> float | None:
    """The playback speed an address's fragment asks the page to start playing at (``#t=12.5&play``: the page's
    default 1x, ``#t=12.5&play=5``: 5x), None if it asks none.

    The page's script reads it by the same rule (``hashPlay``): the first ``play`` part, alone or with a plain
    decimal value that is one of the offered ``SPEEDS``; any other value means no playing.
    """
    for part in fragment.removeprefix("#").split("&"):
        key, sep, value = part.partition("=")
        if key == "play":
            if not sep:
                return 1.0
            return float(value) if _SPEED_FRAGMENT.fullmatch(value) and float(value) in SPEEDS else None
    return None


# ----------------------------------------------------------------------------- the truth log


@dataclass(frozen=True, eq=False)
class TruthLog:
    """The simulator's truth (``sitl serve --log``): the plant's time [s], position world ENU [m], attitude."""

    time_s: np.ndarray
    """(T,) simulated time [s], the vehicle's clock in lockstep"""
    pos_enu_m: np.ndarray
    """(T, 3) true position [m], world ENU"""
    quat_enu_flu: np.ndarray
    """(T, 4) true attitude (w, x, y, z), body FLU -> world ENU"""


def read_truth(path: str | os.PathLike) -> TruthLog:
    """Read the truth log's ``TRUTH_COLUMNS`` (a header line names the columns). A row cut short (the log of a
    run still going, or killed) is left out. Raises ``TruthLogError`` for a missing or unreadable file, a
    header without those columns, or no complete row."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            names = [name.strip() for name in fh.readline().split(",")]
            lines = fh.read().splitlines()
    except FileNotFoundError as exc:
        raise TruthLogError(f"truth log {path} does not exist") from exc
    except OSError as exc:
        raise TruthLogError(f"cannot read truth log {path}: {exc.strerror or exc}") from exc
    missing = [c for c in TRUTH_COLUMNS if c not in names]
    if missing:
        raise TruthLogError(f"truth log {path} has no column {', '.join(missing)} (a header line naming "
                            f"{','.join(TRUTH_COLUMNS)}, ... as sitl serve --log writes)")
    cols = [names.index(c) for c in TRUTH_COLUMNS]
    rows = []
    for line in lines:
        parts = line.split(",")
        if len(parts) != len(names):
            continue
        try:
            rows.append([float(parts[i]) for i in cols])
        except ValueError:
            continue
    data = np.array(rows, dtype=float).reshape(-1, len(TRUTH_COLUMNS))
    data = data[np.all(np.isfinite(data), axis=1)]
    if not data.size:
        raise TruthLogError(f"truth log {path} has no complete row")
    data = data[np.argsort(data[:, 0], kind="stable")]
    return TruthLog(time_s=data[:, 0] * 1e-6, pos_enu_m=data[:, 1:4], quat_enu_flu=data[:, 4:8])


# ----------------------------------------------------------------------------- the page's data


@dataclass(frozen=True, eq=False)
class ReplayData:
    """What the page shows, per frame and for the whole flight: world ENU, SI."""

    frame_time_s: np.ndarray
    """(F,) increasing times [s] of the frames: the logged position samples nearest each 1/fps step"""
    pos_enu_m: np.ndarray
    """(F, 3) the position flown at each frame"""
    ref_pos_enu_m: np.ndarray
    """(F, 3) the reference at each frame (NaN where the log has none)"""
    error_m: np.ndarray
    """(F,) tracking error |flown - reference| [m] at each frame (NaN where there is no reference)"""
    speed_m_s: np.ndarray
    """(F,) speed [m/s]"""
    rotation_enu_flu: np.ndarray
    """(F, 3, 3) R_world_body of the ATTITUDE sample nearest each frame (identity without any)"""
    mode_index: np.ndarray
    """(F,) index into ``modes`` of the mode at each frame, -1 before the first heartbeat"""
    modes: tuple[tuple[float, str], ...]
    """(start [s], vehicle mode) of each mode, in order"""
    item: np.ndarray
    """(F,) the mission item being flown (MISSION_CURRENT.seq) at each frame, -1 before the first"""
    items: tuple[tuple[float, int], ...]
    """(start [s], seq) of each mission item, in order"""
    status_index: np.ndarray
    """(F,) index into ``status`` of the latest STATUSTEXT line at or before each frame, -1 before the first"""
    status: tuple[tuple[float, int, str], ...]
    """(time [s], MAV_SEVERITY, text) of the vehicle's STATUSTEXT lines in time order"""
    truth_pos_enu_m: np.ndarray | None
    """(F, 3) the true position at each frame (the truth row nearest it), None without a truth log"""
    arm_length_m: float
    scale: float
    """the vehicle is drawn this many times its size"""
    has_attitude: bool
    system_id: int
    title: str

    @property
    def shape(self) -> dict[str, np.ndarray]:
        return body_shape(self.arm_length_m, self.scale)

    def vehicle(self, frame: int) -> dict[str, np.ndarray]:
        """The drawn vehicle of ``frame``: world ENU points of each stroke of ``body_shape``."""
        return {name: vehicle_points(self.pos_enu_m[frame], self.rotation_enu_flu[frame], pts)
                for name, pts in self.shape.items()}

    def scene_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) world ENU [m] of a box holding every path and the vehicle anywhere on them (a flat path gets
        some height: each half-width at least a tenth of the largest extent, and 0.5 m)."""
        pts = [self.pos_enu_m, self.ref_pos_enu_m]
        if self.truth_pos_enu_m is not None:
            pts.append(self.truth_pos_enu_m)
        allpts = np.vstack(pts)
        allpts = allpts[np.all(np.isfinite(allpts), axis=1)]
        lo, hi = allpts.min(axis=0), allpts.max(axis=0)
        margin = (1.0 + ROTOR_RADIUS_OF_ARM) * self.arm_length_m * self.scale * 1.2
        half = np.maximum(0.5 * (hi - lo) + margin, max(0.1 * float(np.max(hi - lo)), 0.5))
        mid = 0.5 * (lo + hi)
        return mid - half, mid + half


def _nearest_indices(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """For each of ``at``, the index of the nearest of the increasing ``times`` (ties: the earlier)."""
    hi = np.clip(np.searchsorted(times, at, side="left"), 0, times.size - 1)
    lo = np.clip(hi - 1, 0, times.size - 1)
    return np.where(np.abs(at - times[lo]) <= np.abs(times[hi] - at), lo, hi)


def _latest_indices(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """For each of ``at``, the index of the last of the increasing ``times`` at or before it, -1 if none."""
    return np.searchsorted(times, at, side="right") - 1


def _mode_changes(log: FlightLog) -> list[tuple[float, str]]:
    """(start [s], mode) of each mode the heartbeats show. A mode seen first in a heartbeat starts at the
    vehicle's STATUSTEXT announcing it (``"<event>: <before> -> <after>"``, the commander's transitions) when
    one came since the heartbeat before, else at that heartbeat (they come at 1 Hz)."""
    out: list[tuple[float, str]] = []
    previous_t = -math.inf
    for t, base, custom in zip(log.heartbeat_time_s, log.base_mode, log.custom_mode, strict=True):
        mode = vehicle_mode(int(base), int(custom))
        name = mode.value if mode is not None else f"0x{int(custom):08x}"
        if not out or out[-1][1] != name:
            said = [s.time_s for s in log.status if previous_t <= s.time_s <= t and s.text.endswith(f"-> {name}")]
            out.append((said[-1] if said and out else float(t), name))
        previous_t = float(t)
    return out


def _item_changes(log: FlightLog) -> list[tuple[float, int]]:
    out: list[tuple[float, int]] = []
    for t, seq in zip(log.mission_time_s, log.mission_seq, strict=True):
        if not out or out[-1][1] != int(seq):
            out.append((float(t), int(seq)))
    return out


def _frame_indices(time_s: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the position samples nearest each 1/fps step of the flight, each once, in order."""
    steps = np.arange(time_s[0], time_s[-1] + 0.5 / fps, 1.0 / fps)
    return np.unique(_nearest_indices(time_s, steps))


def replay_data(log: FlightLog, truth: TruthLog | None = None, *, fps: float = DEFAULT_FPS,
                arm_length_m: float | None = None, title: str = "") -> ReplayData:
    """The page's data of a flight: ``log`` decimated to ``fps`` frames per second of flight (1..50), the
    truth's rows nearest the frames when given; the vehicle's arm length from ``VehicleParams`` unless given."""
    if not 1.0 <= fps <= MAX_FPS:
        raise ValueError(f"fps must lie in 1..{MAX_FPS:g} frames per second of flight, got {fps:g}")
    arm = VehicleParams().arm_length_m if arm_length_m is None else float(arm_length_m)
    k = _frame_indices(log.time_s, fps)
    t = log.time_s[k]
    pos, ref = log.pos_enu_m[k], log.ref_pos_enu_m[k]
    if log.attitude_time_s.size:
        order = np.argsort(log.attitude_time_s, kind="stable")  # in time order (a datagram may come late)
        rpy = log.attitude_rpy_rad[order][_nearest_indices(log.attitude_time_s[order], t)]
        rot = np.array([rotation_from_mavlink_rpy(*angles) for angles in rpy])
    else:
        rot = np.repeat(np.eye(3)[None], t.size, axis=0)
    modes, items = _mode_changes(log), _item_changes(log)
    status = sorted(((s.time_s, s.severity, s.text) for s in log.status), key=lambda s: s[0])
    truth_pos = None
    if truth is not None:
        truth_pos = truth.pos_enu_m[_nearest_indices(truth.time_s, t)]
    provisional = ReplayData(
        frame_time_s=t, pos_enu_m=pos, ref_pos_enu_m=ref, error_m=np.linalg.norm(pos - ref, axis=1),
        speed_m_s=np.linalg.norm(log.vel_enu_m_s[k], axis=1), rotation_enu_flu=rot,
        mode_index=_latest_indices(np.array([m[0] for m in modes]), t),
        modes=tuple(modes), item=np.array([items[i][1] if i >= 0 else -1
                                           for i in _latest_indices(np.array([it[0] for it in items]), t)],
                                          dtype=np.int64),
        items=tuple(items), status_index=_latest_indices(np.array([s[0] for s in status]), t), status=tuple(status),
        truth_pos_enu_m=truth_pos, arm_length_m=arm, scale=1.0, has_attitude=bool(log.attitude_time_s.size),
        system_id=log.system_id, title=title)
    lo, hi = provisional.scene_box()
    scale = drawing_scale(float(np.max(hi - lo)), arm)
    return provisional if scale == 1.0 else replace(provisional, scale=scale)


# ----------------------------------------------------------------------------- the page


def _rounded(a: np.ndarray, digits: int) -> list:
    """A JSON-ready nested list: rounded floats, NaN as null."""
    arr = np.round(np.asarray(a, dtype=float), digits)
    return np.where(np.isfinite(arr), arr, None).tolist()


def _line(points: np.ndarray, **kwargs):
    import plotly.graph_objects as go

    return go.Scatter3d(x=_rounded(points[:, 0], 4), y=_rounded(points[:, 1], 4), z=_rounded(points[:, 2], 4),
                        **kwargs)


def _scene_figure(data: ReplayData, frame: int):
    import plotly.graph_objects as go

    fig = go.Figure()
    hover = "%{x:.2f}, %{y:.2f}, %{z:.2f} m"
    fig.add_trace(_line(data.ref_pos_enu_m, mode="lines", name="reference", uid="reference", hovertemplate=hover,
                        line={"color": _COLOURS["reference"], "width": 2, "dash": "dash"}))
    fig.add_trace(_line(data.pos_enu_m, mode="lines", name="flown", uid="flown", hovertemplate=hover,
                        line={"color": _COLOURS["flown"], "width": 3}))
    if data.truth_pos_enu_m is not None:
        fig.add_trace(_line(data.truth_pos_enu_m, mode="lines", name="truth (simulator)", uid="truth",
                            hovertemplate=hover, line={"color": _COLOURS["truth"], "width": 2}))
    size = "" if data.scale == 1.0 else f", drawn {data.scale:g}x size"
    vehicle = data.vehicle(frame)
    fig.add_trace(_line(vehicle["arms"], mode="lines", name=f"vehicle (l = {data.arm_length_m:g} m{size})",
                        uid="arms", legendgroup="vehicle", hoverinfo="skip",
                        line={"color": _COLOURS["arms"], "width": 7}))
    fig.add_trace(_line(vehicle["nose"], mode="lines", name="nose (+x, rotor 3)", uid="nose", legendgroup="vehicle",
                        hoverinfo="skip", line={"color": _COLOURS["nose"], "width": 7}))
    fig.add_trace(_line(vehicle["rotors"], mode="lines", name="rotors", uid="rotors", legendgroup="vehicle",
                        showlegend=False, hoverinfo="skip", line={"color": _COLOURS["rotors"], "width": 4}))
    fig.add_trace(_line(vehicle["hubs"], mode="markers", name="rotor hubs", uid="hubs", legendgroup="vehicle",
                        showlegend=False, text=["rotor 1", "rotor 2", "rotor 3", "rotor 4"],
                        hovertemplate="%{text}<extra></extra>", marker={"color": _COLOURS["arms"], "size": 3}))
    fig.add_trace(_line(data.ref_pos_enu_m[frame:frame + 1], mode="markers", name="reference now", uid="ref_now",
                        hovertemplate="reference " + hover + "<extra></extra>",
                        marker={"color": _COLOURS["reference"], "size": 4, "symbol": "diamond"}))
    if data.truth_pos_enu_m is not None:
        fig.add_trace(_line(data.truth_pos_enu_m[frame:frame + 1], mode="markers", name="truth now", uid="truth_now",
                            hovertemplate="truth " + hover + "<extra></extra>",
                            marker={"color": _COLOURS["truth"], "size": 4}))
    lo, hi = data.scene_box()
    span = hi - lo
    axes = {f"{axis}axis": {"title": {"text": f"{axis} {name} [m]"}, "range": [float(a), float(b)],
                            "autorange": False}
            for axis, name, a, b in zip("xyz", ("east", "north", "up"), lo, hi, strict=True)}
    ratio = span / span.max()
    fig.update_layout(
        template="plotly_white", margin={"l": 0, "r": 0, "t": 0, "b": 0}, uirevision="replay",
        legend={"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.7)"},
        scene={**axes, "aspectmode": "manual",
               "aspectratio": {"x": float(ratio[0]), "y": float(ratio[1]), "z": float(ratio[2])},
               "camera": {"eye": {"x": 1.35, "y": -1.35, "z": 0.9}}, "uirevision": "replay"})
    return fig


def _timeline_figure(data: ReplayData):
    import plotly.graph_objects as go

    t = data.frame_time_s
    end = float(t[-1])
    fig = go.Figure()
    err_cm = data.error_m * 100.0
    fig.add_trace(go.Scatter(x=_rounded(t, 3), y=_rounded(err_cm, 2), mode="lines", name="tracking error",
                             line={"color": _COLOURS["flown"], "width": 1.5},
                             hovertemplate="t = %{x:.2f} s: %{y:.2f} cm<extra></extra>"))
    for label, spans in (("mode", data.modes), ("item", data.items)):
        if not spans:
            continue
        starts = np.array([max(s[0], float(t[0])) for s in spans])
        ends = np.append(starts[1:], end)
        names = [str(s[1]) for s in spans]
        colours = ([_MODE_COLOURS.get(n, "#dddddd") for n in names] if label == "mode"
                   else ["#c7c7c7" if i % 2 else "#8c8c8c" for i in range(len(names))])
        fig.add_trace(go.Bar(base=_rounded(starts, 3), x=_rounded(ends - starts, 3), y=[label] * len(spans),
                             orientation="h", yaxis="y2", name=label, showlegend=False, marker={"color": colours},
                             text=names if label == "mode" else None, textposition="inside",
                             insidetextanchor="middle",
                             customdata=np.stack([starts, ends], axis=1).round(2).tolist(),
                             hovertext=[f"{label} {n}" for n in names],
                             hovertemplate="%{hovertext}: %{customdata[0]:.2f} .. %{customdata[1]:.2f} s"
                                           "<extra></extra>"))
    fig.update_layout(
        template="plotly_white", margin={"l": 60, "r": 20, "t": 10, "b": 40}, showlegend=False, barmode="overlay",
        xaxis={"title": {"text": "t [s] (the vehicle's clock)"}, "range": [float(t[0]), end]},
        yaxis={"title": {"text": "error [cm]"}, "domain": [0.0, 0.62], "rangemode": "tozero"},
        yaxis2={"domain": [0.7, 1.0], "type": "category", "categoryorder": "array",
                "categoryarray": ["item", "mode"], "fixedrange": True},
        shapes=[{"type": "line", "xref": "x", "yref": "paper", "x0": float(t[0]), "x1": float(t[0]), "y0": 0,
                 "y1": 1, "line": {"color": _COLOURS["nose"], "width": 2}}])
    return fig


def _page_json(data: ReplayData, trace_uids: list[str]) -> dict:
    """The frames and what the script needs to draw them; ``trace_uids`` the scene's traces in order."""
    return {
        "t": _rounded(data.frame_time_s, 3),
        "pos": _rounded(data.pos_enu_m, 5),
        "ref": [None if row[0] is None else row for row in _rounded(data.ref_pos_enu_m, 4)],
        "truth": None if data.truth_pos_enu_m is None else _rounded(data.truth_pos_enu_m, 4),
        "errCm": _rounded(data.error_m * 100.0, 2),
        "speed": _rounded(data.speed_m_s, 2),
        "R": _rounded(data.rotation_enu_flu.reshape(-1, 9), 7),
        "mode": data.mode_index.tolist(), "modes": [m[1] for m in data.modes],
        "item": data.item.tolist(),
        "status": data.status_index.tolist(), "statusTexts": [s[2] for s in data.status],
        "shape": {name: _rounded(pts, 5) for name, pts in data.shape.items()},
        "vehicleTraces": {name: trace_uids.index(name) for name in _VEHICLE_TRACES},
        "refTrace": trace_uids.index("ref_now"),
        "truthTrace": trace_uids.index("truth_now") if "truth_now" in trace_uids else None,
    }


def _script_json(obj) -> str:
    """JSON for a ``<script type="application/json">`` element (no ``</script>`` can close it early)."""
    text = obj if isinstance(obj, str) else json.dumps(obj, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _events_html(data: ReplayData) -> str:
    if not data.status:
        return "<li>(the vehicle sent no STATUSTEXT)</li>"
    return "\n".join(f'<li><a href="#t={t:.3f}">{t:.2f} s</a> {html.escape(text)}</li>'
                     for t, _severity, text in data.status)


def replay_html(data: ReplayData, *, start_frame: int = 0) -> str:
    """The whole page: plotly.js inlined, the figures and the frames as JSON, the player's script."""
    import plotly.io as pio
    from plotly.offline import get_plotlyjs

    scene_fig = _scene_figure(data, start_frame)
    scene = pio.to_json(scene_fig, validate=True, engine="json")
    timeline = pio.to_json(_timeline_figure(data), validate=True, engine="json")
    err = data.error_m[np.isfinite(data.error_m)]
    summary = (f"vehicle {data.system_id}, {data.frame_time_s[0]:.2f} .. {data.frame_time_s[-1]:.2f} s, "
               f"{data.frame_time_s.size} frames")
    if err.size:
        summary += f", tracking error RMS {np.sqrt(np.mean(err**2)) * 100:.2f} cm, max {err.max() * 100:.2f} cm"
    if not data.has_attitude:
        summary += "; no ATTITUDE in the log: the vehicle is drawn level"
    options = "".join(f'<option value="{s:g}"{" selected" if s == 1.0 else ""}>{s:g}x</option>' for s in SPEEDS)
    page = _PAGE
    for key, value in (("TITLE", html.escape(data.title or "flight")), ("SUMMARY", html.escape(summary)),
                       ("SPEED_OPTIONS", options), ("LAST_FRAME", str(data.frame_time_s.size - 1)),
                       ("EVENTS", _events_html(data)), ("PLOTLYJS", get_plotlyjs()),
                       ("SCENE_JSON", _script_json(scene)), ("TIMELINE_JSON", _script_json(timeline)),
                       ("DATA_JSON", _script_json(_page_json(data, [tr.uid for tr in scene_fig.data]))), ("PLAYER_JS", _PLAYER_JS)):
        page = page.replace(f"@@{key}@@", value)
    return page


def _check_output(out: Path) -> None:
    if out.is_dir():
        raise ReplayOutputError(f"{out} is a folder; name the page's file (for example {out / 'replay.html'})")
    if not out.parent.is_dir():
        raise ReplayOutputError(f"folder {out.parent} of the page {out.name!r} does not exist")
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise ReplayOutputError(f"cannot write the page {out}: folder {out.parent} is not writable")


def write_replay(log: FlightLog, out: str | os.PathLike, truth: TruthLog | None = None, *,
                 fps: float = DEFAULT_FPS, title: str = "") -> Path:
    """Write the replay page of ``log`` (and ``truth``) to ``out``, whole or not at all: into a temporary file
    beside it, renamed over ``out`` once complete. Returns ``out``. Raises ``ReplayOutputError`` when it
    cannot be written there (nothing is left behind)."""
    out = Path(out)
    _check_output(out)
    page = replay_html(replay_data(log, truth, fps=fps, title=title or out.stem)).encode("utf-8")
    try:
        write_atomically(out, page)
    except OSError as exc:
        raise ReplayOutputError(f"cannot write the page {out}: {exc.strerror or exc}") from exc
    return out


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>@@TITLE@@: replay</title>
<style>
body { font-family: system-ui, sans-serif; margin: 0; color: #222; }
header { padding: 6px 12px; border-bottom: 1px solid #ddd; }
header h1 { font-size: 17px; margin: 0; display: inline; }
header span { font-size: 13px; color: #555; margin-left: 10px; }
#replay-controls { display: flex; align-items: center; gap: 10px; padding: 6px 12px; font-size: 14px; }
#replay-slider { flex: 1; }
#replay-clock { font-variant-numeric: tabular-nums; min-width: 80px; text-align: right; }
#replay-main { display: flex; }
#replay-scene { width: 66%; height: 560px; }
#replay-side { width: 34%; height: 560px; overflow: auto; font-size: 13px; padding: 0 10px; box-sizing: border-box; }
#replay-readout { font-variant-numeric: tabular-nums; line-height: 1.5; }
#replay-readout b { display: inline-block; min-width: 115px; font-weight: 600; }
#replay-events { padding-left: 16px; margin: 4px 0; }
#replay-events a { font-variant-numeric: tabular-nums; }
#replay-timeline { width: 100%; height: 250px; }
</style>
</head>
<body>
<header><h1>@@TITLE@@</h1><span>@@SUMMARY@@</span></header>
<div id="replay-controls">
<button id="replay-play" type="button" title="play / pause (space)">&#9654; play</button>
<label>speed <select id="replay-speed">@@SPEED_OPTIONS@@</select></label>
<input id="replay-slider" type="range" min="0" max="@@LAST_FRAME@@" step="1" value="0" aria-label="time">
<span id="replay-clock"></span>
</div>
<div id="replay-main">
<div id="replay-scene"></div>
<div id="replay-side">
<div id="replay-readout"></div>
<h3>The vehicle's messages</h3>
<ul id="replay-events">
@@EVENTS@@
</ul>
</div>
</div>
<div id="replay-timeline"></div>
<script>@@PLOTLYJS@@</script>
<script type="application/json" id="replay-scene-figure">@@SCENE_JSON@@</script>
<script type="application/json" id="replay-timeline-figure">@@TIMELINE_JSON@@</script>
<script type="application/json" id="replay-data">@@DATA_JSON@@</script>
<script>@@PLAYER_JS@@</script>
</body>
</html>
"""

_PLAYER_JS = r"""
(function () {
  "use strict";
  const body = document.body;
  window.addEventListener("error", function (e) { body.setAttribute("data-replay-error", String(e.message)); });
  const D = JSON.parse(document.getElementById("replay-data").textContent);
  const sceneFig = JSON.parse(document.getElementById("replay-scene-figure").textContent);
  const timelineFig = JSON.parse(document.getElementById("replay-timeline-figure").textContent);
  const scene = document.getElementById("replay-scene"), timeline = document.getElementById("replay-timeline");
  const slider = document.getElementById("replay-slider"), play = document.getElementById("replay-play");
  const speedSel = document.getElementById("replay-speed"), clock = document.getElementById("replay-clock");
  const readout = document.getElementById("replay-readout");
  const n = D.t.length, config = {responsive: true, displaylogo: false};
  const TICK_MS = 1000 / 60;  // a timer, not requestAnimationFrame: it keeps to the clock in a headless browser too
  const NUMBER = /^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*$/;

  function nearestFrame(t) {  // as ground_station.replay.nearest_frame: the nearest, of two the earlier
    if (!isFinite(t)) return 0;
    let lo = 0, hi = n;
    while (lo < hi) { const mid = (lo + hi) >> 1; if (D.t[mid] < t) lo = mid + 1; else hi = mid; }
    if (lo >= n) return n - 1;
    if (lo > 0 && t - D.t[lo - 1] <= D.t[lo] - t) return lo - 1;
    return lo;
  }
  function hashTime(hash) {  // as ground_station.replay.time_from_fragment
    for (const part of hash.replace(/^#/, "").split("&")) {
      const at = part.indexOf("=");
      if (at >= 0 && part.slice(0, at) === "t" && NUMBER.test(part.slice(at + 1))) return Number(part.slice(at + 1));
    }
    return null;
  }
  const speeds = Array.from(speedSel.options).map(function (o) { return Number(o.value); });
  function hashPlay(hash) {  // as ground_station.replay.play_from_fragment
    for (const part of hash.replace(/^#/, "").split("&")) {
      const i = part.indexOf("="), key = i < 0 ? part : part.slice(0, i), value = part.slice(i + 1);
      if (key === "play") {
        if (i < 0) return 1;
        return /^[0-9]+(\.[0-9]+)?$/.test(value) && speeds.indexOf(Number(value)) >= 0 ? Number(value) : null;
      }
    }
    return null;
  }
  function place(points, k) {  // world ENU = pos + R p, R row-major
    const p = D.pos[k], R = D.R[k], xs = [], ys = [], zs = [];
    for (const b of points) {
      if (b[0] === null) { xs.push(null); ys.push(null); zs.push(null); continue; }
      xs.push(p[0] + R[0] * b[0] + R[1] * b[1] + R[2] * b[2]);
      ys.push(p[1] + R[3] * b[0] + R[4] * b[1] + R[5] * b[2]);
      zs.push(p[2] + R[6] * b[0] + R[7] * b[1] + R[8] * b[2]);
    }
    return [xs, ys, zs];
  }
  function fmt(v, digits, unit) { return v === null || v === undefined ? "-" : v.toFixed(digits) + " " + unit; }
  function row(name, value) { return "<b>" + name + "</b>" + value + "<br>"; }
  function escapeHtml(s) {
    return s.replace(/[&<>"]/g, function (c) { return {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]; });
  }

  let current = -1, playing = false, drawing = false, t0 = 0, wall0 = 0;
  function show(k) {
    current = k;
    const upd = {x: [], y: [], z: []}, idx = [];
    for (const name of Object.keys(D.vehicleTraces)) {
      const xyz = place(D.shape[name], k);
      upd.x.push(xyz[0]); upd.y.push(xyz[1]); upd.z.push(xyz[2]); idx.push(D.vehicleTraces[name]);
    }
    const ref = D.ref[k];
    upd.x.push(ref ? [ref[0]] : []); upd.y.push(ref ? [ref[1]] : []); upd.z.push(ref ? [ref[2]] : []);
    idx.push(D.refTrace);
    if (D.truthTrace !== null) {
      const tr = D.truth[k];
      upd.x.push([tr[0]]); upd.y.push([tr[1]]); upd.z.push([tr[2]]); idx.push(D.truthTrace);
    }
    slider.value = k;
    clock.textContent = D.t[k].toFixed(2) + " s";
    body.setAttribute("data-replay-frame", String(k));  // the moment shown, for a reader of the page (and its tests)
    body.setAttribute("data-replay-t", String(D.t[k]));
    const p = D.pos[k], item = D.item[k], st = D.status[k];
    let text = row("t", D.t[k].toFixed(2) + " s (frame " + k + " of " + n + ")")
      + row("mode", D.mode[k] >= 0 ? D.modes[D.mode[k]] : "-")
      + row("mission item", item >= 0 ? String(item) : "-")
      + row("tracking error", fmt(D.errCm[k], 2, "cm") + " |flown - reference|")
      + row("position", p.map(function (v) { return v.toFixed(2); }).join(", ") + " m (ENU)")
      + row("speed", fmt(D.speed[k], 2, "m/s"));
    if (D.truth) {
      const tr = D.truth[k];
      const d = Math.hypot(tr[0] - p[0], tr[1] - p[1], tr[2] - p[2]) * 100;
      text += row("truth - flown", d.toFixed(2) + " cm");
      if (ref) text += row("truth - reference", (Math.hypot(tr[0] - ref[0], tr[1] - ref[1], tr[2] - ref[2]) * 100)
        .toFixed(2) + " cm");
    }
    text += row("last message", st >= 0 ? escapeHtml(D.statusTexts[st]) : "-");
    readout.innerHTML = text;
    return Promise.all([Plotly.restyle(scene, upd, idx),
                        Plotly.relayout(timeline, {"shapes[0].x0": D.t[k], "shapes[0].x1": D.t[k]})]);
  }
  function writeHash() { history.replaceState(null, "", "#t=" + D.t[current].toFixed(2)); }
  function seek(t) { pause(false); show(nearestFrame(t)); }
  function pause(hash) {
    playing = false; play.innerHTML = "&#9654; play";
    if (hash !== false && current >= 0) writeHash();
  }
  function speed() { return Number(speedSel.value) || 1; }
  function tick() {
    if (!playing) return;
    const t = t0 + speed() * (performance.now() - wall0) / 1000;  // the clock start() read
    if (t >= D.t[n - 1]) { show(n - 1); pause(); return; }
    const k = nearestFrame(t);
    if (k !== current && !drawing) {
      drawing = true;
      show(k).then(function () { drawing = false; }, function () { drawing = false; });
    }
    setTimeout(tick, TICK_MS);
  }
  function start() {
    if (current >= n - 1) show(0);
    playing = true; play.innerHTML = "&#10074;&#10074; pause";
    t0 = D.t[current]; wall0 = performance.now();
    setTimeout(tick, TICK_MS);
  }
  play.addEventListener("click", function () { if (playing) pause(); else start(); });
  speedSel.addEventListener("change", function () { if (playing) { t0 = D.t[current]; wall0 = performance.now(); } });
  slider.addEventListener("input", function () { pause(false); show(Number(slider.value)); });
  slider.addEventListener("change", writeHash);
  window.addEventListener("hashchange", function () {
    const t = hashTime(location.hash);
    if (t !== null && nearestFrame(t) !== current) seek(t);
  });
  document.addEventListener("keydown", function (e) {
    if (e.code === "Space" && e.target.tagName !== "SELECT" && e.target.tagName !== "BUTTON") {
      e.preventDefault(); if (playing) pause(); else start();
    }
  });

  const wanted = hashTime(location.hash), playAt = hashPlay(location.hash);
  Promise.all([Plotly.newPlot(scene, sceneFig.data, sceneFig.layout, config),
               Plotly.newPlot(timeline, timelineFig.data, timelineFig.layout,
                              Object.assign({}, config, {displayModeBar: false}))])
    .then(function () {
      timeline.on("plotly_click", function (ev) {
        const pt = ev.points && ev.points[0];
        if (pt && pt.data.type === "scatter") { seek(pt.x); writeHash(); }
      });
      return show(wanted === null ? 0 : nearestFrame(wanted));
    })
    .then(function () {
      const hubs = scene.data[D.vehicleTraces.hubs], r = scene.getBoundingClientRect();
      body.setAttribute("data-replay-hubs", JSON.stringify([hubs.x, hubs.y, hubs.z]));
      body.setAttribute("data-replay-scene", JSON.stringify([r.left, r.top, r.width, r.height]));
      body.setAttribute("data-replay-ready", "1");
      if (playAt !== null) { speedSel.value = String(playAt); start(); }
    })
    .catch(function (err) {
      body.setAttribute("data-replay-error", String(err && err.message ? err.message : err));
      throw err;
    });
})();
"""
