"""Figures of a flight read from its telemetry log, after the thesis's: path, position error, rotor speeds.

Drawn with matplotlib's object interface on the Agg canvas (PNG, no screen, no pyplot state).
All axes are world ENU and SI, the position error in centimetres.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ground_station.telemetry import FlightLog

__all__ = ["FIGURE_NAMES", "PlotOutputError", "plot_flight"]

FIGURE_NAMES = ("path_3d", "position_error", "rotor_speeds")
"""the figures ``plot_flight`` writes, in order, as ``<name>.png`` or ``<prefix>_<name>.png``"""
_DPI = 110
_AXES = ("x east", "y north", "z up")


class PlotOutputError(ValueError):
    """The figures cannot be written where asked (missing folder, not writable)."""


def _targets(out_dir_or_prefix: str | os.PathLike) -> list[Path]:
    out = Path(out_dir_or_prefix)
    if out.is_dir():
        return [out / f"{name}.png" for name in FIGURE_NAMES]
    if str(out_dir_or_prefix).endswith(("/", os.sep)):
        raise PlotOutputError(f"output folder {out} does not exist")
    if not out.parent.is_dir():
        raise PlotOutputError(f"folder {out.parent} of the output prefix {out.name!r} does not exist")
    return [out.parent / f"{out.name}_{name}.png" for name in FIGURE_NAMES]


def _save(fig: Figure, path: Path) -> None:
    try:
        fig.savefig(path, dpi=_DPI)
    except OSError as exc:
        raise PlotOutputError(f"cannot write figure {path}: {exc.strerror or exc}") from exc


def _has_reference(log: FlightLog) -> bool:
    return bool(np.any(np.all(np.isfinite(log.ref_pos_enu_m), axis=1)))


def _path_figure(log: FlightLog) -> Figure:
    fig = Figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    pts = [log.pos_enu_m]
    if _has_reference(log):
        ax.plot(*log.ref_pos_enu_m.T, "k--", lw=1.0, label="reference")
        pts.append(log.ref_pos_enu_m[np.all(np.isfinite(log.ref_pos_enu_m), axis=1)])
    ax.plot(*log.pos_enu_m.T, "C0", lw=1.3, label="flown")
    ax.scatter(*log.pos_enu_m[0], color="C2", s=25, label="start", depthshade=False)
    ax.scatter(*log.pos_enu_m[-1], color="C3", s=25, label="end", depthshade=False)
    allpts = np.vstack(pts)
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    half = np.maximum(0.5 * (hi - lo), max(0.1 * float(np.max(hi - lo)), 0.05))  # a flat path keeps some height
    mid = 0.5 * (lo + hi)
    for setter, m, h in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, half, strict=True):
        setter(m - 1.05 * h, m + 1.05 * h)
    ax.set_box_aspect(half, zoom=0.88)  # equal scale on the three axes
    for axis, h in zip((ax.xaxis, ax.yaxis, ax.zaxis), half, strict=True):
        axis.set_major_locator(MaxNLocator(max(3, min(9, round(8 * h / half.max())))))
    for setter, name in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), _AXES, strict=True):
        setter(f"{name} [m]")
    err = _rmse_m(log)
    title = "Path flown and reference (world ENU)"
    if err is not None:
        title += f"\nRMSE {err * 100:.2f} cm"
    ax.set_title(title)
    ax.legend(loc="upper left")
    return fig


def _rmse_m(log: FlightLog) -> float | None:
    e = log.position_error_m
    ok = np.all(np.isfinite(e), axis=1)
    return float(np.sqrt(np.mean(np.sum(e[ok] ** 2, axis=1)))) if ok.any() else None


def _error_figure(log: FlightLog) -> Figure:
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    err_cm = log.position_error_m * 100.0
    changes = log.mission_time_s[1:][np.diff(log.mission_seq) != 0] if log.mission_seq.size > 1 else []
    for i, (ax, name) in enumerate(zip(axes, _AXES, strict=True)):
        e = err_cm[:, i]
        ok = np.isfinite(e)
        if ok.any():
            rms, peak = float(np.sqrt(np.mean(e[ok] ** 2))), float(np.abs(e[ok]).max())
            ax.plot(log.time_s, e, f"C{i}", lw=1.0, label=f"e_{name[0]} (RMS {rms:.2f} cm, max {peak:.2f} cm)")
        else:
            ax.text(0.5, 0.5, "no reference (POSITION_TARGET_LOCAL_NED) in the log", transform=ax.transAxes,
                    ha="center", va="center")
        for t in changes:
            ax.axvline(t, color="0.6", lw=0.7, ls=":")
        ax.axhline(0.0, color="0.3", lw=0.5)
        ax.set_ylabel(f"{name} error [cm]")
        ax.grid(True, alpha=0.3)
        if ok.any():
            ax.legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("Position error, flown minus reference, per axis (world ENU)"
                      + ("; dotted: next mission item" if len(changes) else ""))
    return fig


def _rotor_figure(log: FlightLog) -> Figure:
    fig = Figure(figsize=(10, 5), layout="constrained")
    ax = fig.add_subplot()
    if log.rotor_time_s.size:
        for i in range(log.rotor_speed_rad_s.shape[1]):
            ax.plot(log.rotor_time_s, log.rotor_speed_rad_s[:, i], f"C{i}", lw=1.0, label=f"rotor {i + 1}")
        ax.legend(loc="upper right")
    else:
        ax.text(0.5, 0.5, "no rotor speeds (ACTUATOR_OUTPUT_STATUS) in the log", transform=ax.transAxes,
                ha="center", va="center")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rotor speed command [rad/s]")
    ax.set_title("Rotor speeds")
    ax.grid(True, alpha=0.3)
    return fig


def plot_flight(log: FlightLog, out_dir_or_prefix: str | os.PathLike) -> list[Path]:
    """Write the flight's figures as PNG and return their paths, in ``FIGURE_NAMES`` order.

    (a) ``path_3d``: the 3D path flown against the reference [m]; (b) ``position_error``: flown
    minus reference position per axis [cm] over time, with RMS and maximum; (c)
    ``rotor_speeds``: the rotor speed commands [rad/s] over time. ``out_dir_or_prefix`` an
    existing folder gives ``<folder>/<name>.png``, anything else is a prefix:
    ``<prefix>_<name>.png`` in the prefix's (existing) folder. Raises ``PlotOutputError`` if
    the folder is missing or a file cannot be written.
    """
    targets = _targets(out_dir_or_prefix)
    for build, path in zip((_path_figure, _error_figure, _rotor_figure), targets, strict=True):
        _save(build(log), path)
    return targets
