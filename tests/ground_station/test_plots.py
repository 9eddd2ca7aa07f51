"""The flight figures: written where asked, real PNG images of a sensible size, clear errors otherwise."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from matplotlib.image import imread

from ground_station.plots import FIGURE_NAMES, PlotOutputError, plot_flight
from ground_station.telemetry import FlightLog

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def make_log(*, with_reference: bool = True, with_rotors: bool = True) -> FlightLog:
    t = np.arange(0.0, 6.0, 0.02)
    ref = np.stack([2 * np.cos(t), 2 * np.sin(t), 1.5 + 0.1 * t], axis=1)
    pos = ref + np.stack([0.01 * np.sin(3 * t), -0.02 * np.cos(2 * t), 0.005 + 0 * t], axis=1)
    rt = t[::5]
    empty = np.zeros(0)
    return FlightLog(
        system_id=1, time_s=t, pos_enu_m=pos, vel_enu_m_s=np.gradient(pos, t, axis=0),
        ref_pos_enu_m=ref if with_reference else np.full_like(ref, np.nan),
        attitude_time_s=t, attitude_rpy_rad=np.zeros((t.size, 3)),
        rotor_time_s=rt if with_rotors else empty,
        rotor_speed_rad_s=(400 + np.stack([np.sin(rt + k) for k in range(4)], axis=1) * 10) if with_rotors
        else np.zeros((0, 4)),
        mission_time_s=np.array([0.0, 2.0, 4.0]), mission_seq=np.array([0, 1, 2]),
        heartbeat_time_s=empty, base_mode=empty.astype(int), custom_mode=empty.astype(int),
        system_status=empty.astype(int), status=(), skipped_records=0)


def png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.mark.timeout(120)
def test_figures_in_a_folder(tmp_path):
    paths = plot_flight(make_log(), tmp_path)
    assert [p.name for p in paths] == [f"{name}.png" for name in FIGURE_NAMES]
    assert [p.parent for p in paths] == [tmp_path] * 3
    sizes = {}
    for p in paths:
        assert p.is_file()
        assert 20_000 < p.stat().st_size < 3_000_000, (p.name, p.stat().st_size)
        width, height = png_size(p)
        assert 600 <= width <= 2000 and 400 <= height <= 2000
        sizes[p.name] = (width, height)
        pixels = imread(p)
        # a figure with curves, text and axes, not a blank canvas
        assert len(np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0)) > 50
    assert sizes["path_3d.png"] == (880, 770)  # 8 x 7 in at 110 dpi
    assert sizes["position_error.png"] == (1100, 770)
    assert sizes["rotor_speeds.png"] == (1100, 550)


@pytest.mark.timeout(120)
def test_figures_with_a_prefix_and_without_reference_or_rotors(tmp_path):
    paths = plot_flight(make_log(with_reference=False, with_rotors=False), tmp_path / "run7")
    assert [p.name for p in paths] == [f"run7_{name}.png" for name in FIGURE_NAMES]
    for p in paths:
        assert png_size(p)[0] > 0 and p.stat().st_size > 10_000


@pytest.mark.timeout(30)
def test_bad_output_paths(tmp_path):
    with pytest.raises(PlotOutputError, match="does not exist"):
        plot_flight(make_log(), tmp_path / "missing" / "run")
    with pytest.raises(PlotOutputError, match="does not exist"):
        plot_flight(make_log(), str(tmp_path / "missing") + "/")
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(PlotOutputError):
        plot_flight(make_log(), blocker / "run")
    assert issubclass(PlotOutputError, ValueError)
    assert not list((tmp_path).glob("*.png"))
