"""The compiled flight loop (``sitl/compiled_loop.py``) against today's (``sitl/batch.py``): the same flights, bit for
bit, for every controller and option; the random streams it relies on; what it refuses; its cache, and how a changed
dependency invalidates it."""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numba import njit
from numba.core.dispatcher import Dispatcher

from flightstack.estimation.noise import SensorNoise
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from flightstack.trajectory.piecewise_linear import PiecewiseLinear
from flightstack.trajectory.planning import plan
from sitl import compiled_loop
from sitl.batch import run_closed_loop
from sitl.compiled_loop import fly_compiled
from sitl.environment import Environment
from sitl.physics import SAMPLE_SIZE
from sitl.plant import Plant

P = VehicleParams()
HOP = PiecewiseLinear([[0, 0, 2], [2, 1, 2.5]], 3.0)
CONTROLLERS = ("successive", "lqg", "feedback_lin", "geometric")
OPTIONS = {
    "noise": {},
    "noise off": {"noise": SensorNoise.off()},
    "wind, gusts and drag": {"env": Environment(wind_force_n=(0.4, -0.2, 0.0), gust_std_n=0.1,
                                                drag_kg_s=(0.1, 0.1, 0.2))},
    "plant errors": {"mass_scale": 1.2, "inertia_scale": 0.8, "thrust_scale": 0.9, "rotor_time_scale": 1.5,
                     "seed": np.random.SeedSequence(42)},
    "no delay": {"delay_samples": 0},
    "two samples of delay": {"delay_samples": 2},
    "no compensation": {"delay_compensation": False},
    "500 Hz": {"rate_hz": 500.0},
    "too heavy to hover": {"mass_scale": 2.4},
}
"""the hop's flights, with sensor noise on unless said"""

PER_TICK = ("time_s", "pos_m", "ref_pos_m", "rotor_speed_rad_s", "rotor_cmd_rad_s", "tilt_deg", "quat", "saturated")
FIGURES = ("rmse_m", "rmse_axis_m", "max_error_m", "max_error_axis_m", "final_error_m", "saturation_fraction",
           "peak_tilt_deg", "peak_rotor_speed_rad_s", "completed", "reason", "flown_s")
"""the summary's figures of the flight (the rest are wall-clock times)"""
TOLERANCE = {"pos_m": 1e-14, "rotor_speed_rad_s": 2e-11, "rotor_cmd_rad_s": 2e-11, "tilt_deg": 2e-11, "quat": 1e-14}
"""the LQG's, where numba's BLAS or libm are not numpy's: about 10 times the largest differences a port with every
sum in sequential order showed on these flights and on the spiral (5.6e-16 m, 1.6e-12 rad/s, 2.1e-12 deg, 1.2e-15)"""


@functools.cache
def spline() -> object:
    """A spline flight of 4 s through four waypoints, yawing from 0 to 2 rad."""
    waypoints = [[0, 0, 1.5], [2, 0, 2], [2, 2, 2.5], [0, 2, 2]]
    return plan("spline", waypoints, P, time_s=4.0, yaws_rad=[0.0, 0.5, 1.2, 2.0]).trajectory


@njit
def _numba_dot(A, x, out):
    np.dot(A, x, out)


@functools.cache
def lqg_is_bit_for_bit() -> bool:
    """Whether numba's ``np.dot`` (scipy's BLAS) sums as numpy's ``@`` (numpy's BLAS) does, and numpy's cos and sin
    are libm's, on a sample of the LQG's shapes and angles: then its flights are bit for bit today's as well."""
    rng = np.random.default_rng(0)
    for shape in ((12, 12), (12, 4), (12, 9), (3, 3)):
        for _ in range(50):
            A, x, out = rng.standard_normal(shape), rng.standard_normal(shape[1]), np.empty(shape[0])
            _numba_dot(A, x, out)
            if not np.array_equal(out, A @ x):
                return False
    angles = rng.uniform(-4.0, 4.0, 1000)
    return (np.array_equal(np.cos(angles), [math.cos(a) for a in angles])
            and np.array_equal(np.sin(angles), [math.sin(a) for a in angles]))


def assert_same_flight(today, compiled, exact: bool = True) -> None:
    """Every per-tick array and every figure of the summary equal (within ``TOLERANCE`` unless ``exact``)."""
    assert (len(compiled.time_s), compiled.completed, compiled.reason) == \
        (len(today.time_s), today.completed, today.reason)
    for name in PER_TICK:
        a, b = getattr(today, name), getattr(compiled, name)
        if exact or name not in TOLERANCE:
            assert np.array_equal(a, b, equal_nan=True), name
        else:
            np.testing.assert_allclose(b, a, rtol=0.0, atol=TOLERANCE[name], err_msg=name)
    s, c = today.summary(), compiled.summary()
    for key in FIGURES:
        assert c[key] == (s[key] if exact or isinstance(s[key], (bool, str)) else pytest.approx(s[key], abs=1e-13)), key


def fly_both(controller: str, trajectory, **options):
    kw = {"noise": SensorNoise(), "seed": 7, "settle_s": 1.0, **options}
    return run_closed_loop(controller, trajectory, P, **kw), fly_compiled(controller, trajectory, P, **kw)


# --- the same flights ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("option", OPTIONS)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_compiled_loop_flies_todays_hop_bit_for_bit(controller, option):
    today, compiled = fly_both(controller, HOP, **OPTIONS[option])
    assert_same_flight(today, compiled, exact=controller != "lqg" or lqg_is_bit_for_bit())
    if option == "too heavy to hover":  # lost: the same reason, at the same tick
        assert not compiled.completed and compiled.reason


@pytest.mark.parametrize("flight", ["spline", "sinusoid"])
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_compiled_loop_flies_todays_yawing_flights_bit_for_bit(controller, flight):
    """A spline through waypoints and the analytic sinusoid, both yawing (the LQG's torque map turns with the yaw)."""
    trajectory = spline() if flight == "spline" else Sinusoid(duration=3.0)
    today, compiled = fly_both(controller, trajectory, seed=3, settle_s=0.5)
    assert_same_flight(today, compiled, exact=controller != "lqg" or lqg_is_bit_for_bit())


@pytest.mark.parametrize("controller, weights", [
    ("successive", {"inner": "lqr", "rho": 0.3}),
    ("lqg", {"k_ref": 1.5, "noise": SensorNoise().scaled(white=2.0)}),
    ("feedback_lin", {"f_min": 1.0, "r": (2.0, 2.0, 2.0, 1.0)}),
    ("geometric", {"kx": 5.0, "kR": 0.1}),
])
def test_gains_are_read_from_the_controller_so_other_weights_fly_the_same_too(controller, weights):
    today, compiled = fly_both(controller, HOP, weights=weights, settle_s=0.5)
    assert_same_flight(today, compiled, exact=controller != "lqg" or lqg_is_bit_for_bit())


# --- the random streams --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("gusts", [True, False])
@pytest.mark.parametrize("sensor_draws", [18, 9, 0])
def test_numpy_draws_the_same_normals_in_one_block_as_the_loop_draws_them_call_by_call(sensor_draws, gusts):
    """Per tick the sensor sample's ``standard_normal(n)``, then the gust's ``normal(size=3)``: one
    ``standard_normal`` of the total gives the same numbers in the same order."""
    rng = np.random.default_rng(11)
    calls = []
    for _ in range(300):
        calls.append(rng.standard_normal(sensor_draws))
        if gusts:
            calls.append(rng.normal(size=3))
    one_by_one = np.concatenate(calls)
    assert np.array_equal(np.random.default_rng(11).standard_normal(len(one_by_one)), one_by_one)


# --- what it refuses, and how it ends a flight ---------------------------------------------------------------------

@pytest.mark.parametrize("controller, weights, option", [
    ("lqg", {"kalman": "time-varying"}, "kalman"),
    ("feedback_lin", {"mass_tau_s": 1.0}, "mass_tau_s"),
    ("feedback_lin", {"plant_mass_kg": 0.5}, "plant_mass_kg"),
])
def test_an_option_the_compiled_loop_does_not_fly_is_refused_by_name(controller, weights, option):
    with pytest.raises(ValueError, match=option):
        fly_compiled(controller, HOP, weights=weights, settle_s=0.1)


@pytest.mark.parametrize("delay", [-1, 1.0])
def test_a_bad_delay_is_refused_as_today(delay):
    with pytest.raises(ValueError, match="delay_samples"):
        fly_compiled("geometric", HOP, delay_samples=delay)


@pytest.mark.parametrize("law", [compiled_loop.LAW_GEOMETRIC, compiled_loop.LAW_LQG])
def test_the_euler_rate_singularity_ends_the_tick_with_theta_not_with_an_exception(law):
    """A sample pitched by 90 degrees: the tick fails and returns theta; the flight's reason names it."""
    args = compiled_loop._signature_arguments()
    vec, mats, refs = args[6], args[7], args[10]
    sample = np.zeros(SAMPLE_SIZE)
    sample[12:16] = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)
    memory = tuple(np.zeros(n) for n in (4, 4, 2, compiled_loop.POINT_SIZE, 12, 12, 12, 3))
    ok, theta = compiled_loop._vehicle(law, True, True, sample, refs[0], refs[0], vec, mats, memory, np.empty(4))
    assert not ok and theta == pytest.approx(math.pi / 2)
    reason = compiled_loop._reason(compiled_loop.STOP_SINGULAR, 10, 4000, np.array([theta, 0.0, 0.0, 0.0]))
    assert reason.startswith("controller: Euler rate map singular at theta = 1.570796") and "t = 0.040 s" in reason


def test_an_exception_in_a_kernel_ends_the_flight_with_a_reason_not_an_exception():
    """A plant of zero mass: the sensor sample's specific force divides by zero, which numba raises."""
    args = list(compiled_loop._signature_arguments())
    args[1] = 1  # one tick
    plant = args[8]
    plant[0][6] = 1.0  # a unit quaternion: the state is finite, the mass (a constant) zero
    args[11] = np.zeros(2, np.int64)
    args[12] = (np.zeros((1, 3)),) + tuple(np.zeros((1, 4)) for _ in range(4))
    args[13], args[14] = np.zeros(1), np.zeros(1, bool)
    assert compiled_loop._fly(*args) == (0, compiled_loop.STOP_KERNEL)
    assert compiled_loop._reason(compiled_loop.STOP_KERNEL, 0, 4000, args[15]).startswith("kernel: ")


def test_a_plant_error_is_worded_as_todays_loop_words_it():
    bad = np.full(4, np.nan)
    with pytest.raises(ValueError) as raised:
        Plant(P).step(bad, 4000)
    assert compiled_loop._reason(compiled_loop.STOP_PLANT, 3, 4000, bad) == f"plant: {raised.value}"


# --- the cache -----------------------------------------------------------------------------------------------------

def test_every_kernel_here_is_cached_and_stamped_with_the_files_it_depends_on():
    """This file's kernels use the dependency-stamped locator; every kernel they call is from this file or from a
    file in KERNEL_SOURCES, and so is sitl/layout.py, whose constants they freeze."""
    own = [d for d in vars(compiled_loop).values() if isinstance(d, Dispatcher)]
    here = [d for d in own if d.py_func.__module__ == compiled_loop.__name__]
    assert compiled_loop._fly in here and len(here) >= 10
    for kernel in here:
        locator = kernel._cache._impl.locator
        assert isinstance(locator, compiled_loop._KernelSourcesLocator), kernel
        assert locator.get_source_stamp() == compiled_loop.source_stamp()
    sources = {Path(p).resolve() for p in compiled_loop.KERNEL_SOURCES}
    assert {Path(d.py_func.__code__.co_filename).resolve() for d in own if d not in here} <= sources
    assert {"compiled.py", "physics.py", "layout.py", "compiled_loop.py"} == {n for n, _ in compiled_loop.source_stamp()}


def test_warm_up_fills_the_cache_and_every_flight_uses_its_one_signature():
    compiled_loop.warm_up()
    assert compiled_loop.kernels_cached() is True
    fly_compiled("lqg", HOP, noise=SensorNoise(), env=Environment(gust_std_n=0.1), delay_samples=0, settle_s=0.1)
    fly_compiled("geometric", HOP, rate_hz=500.0, delay_compensation=False, settle_s=0.1)
    assert len(compiled_loop._fly.signatures) == 1


CACHE_FILL = """
    import sys
    from numba import float64
    from sitl import compiled_loop as cl

    kernel = cl._tilt_deg
    assert isinstance(kernel._cache._impl.locator, cl._KernelSourcesLocator)
    assert kernel._cache.cache_path.startswith(sys.argv[1])  # NUMBA_CACHE_DIR is honoured
    assert kernel._cache.load_overload((float64,) * 3, kernel.targetctx) is None  # an empty cache
    kernel(0.1, 0.2, 2.0)  # compiled and saved
"""
CACHE_CHECK = """
    import shutil, sys
    from pathlib import Path
    from numba import float64
    from sitl import compiled_loop as cl

    kernel = cl._tilt_deg

    def hit() -> bool:
        kernel.enable_caching()  # the cache as a new process's import makes it: its stamp computed now
        return kernel._cache.load_overload((float64,) * 3, kernel.targetctx) is not None

    assert hit()  # the other process's machine code
    original = next(p for p in cl.KERNEL_SOURCES if p.endswith("physics.py"))
    copy = Path(sys.argv[1]) / "physics.py"
    shutil.copy(original, copy)
    cl.KERNEL_SOURCES = tuple(str(copy) if p == original else p for p in cl.KERNEL_SOURCES)
    assert hit()  # the same content: the same stamp (content hashes, not file times or places)
    text = copy.read_text()
    copy.write_text(text + "# a change\\n")
    assert not hit()  # a dependency changed: the index misses, and the kernel would compile again
    copy.write_text(text)
    assert hit()
    print("ok")
"""


def test_a_changed_dependency_makes_the_cached_kernels_miss(tmp_path):
    """In a temporary NUMBA_CACHE_DIR: one process compiles a kernel of compiled_loop.py; a second loads it, and
    misses once a dependency's content changes (a copy of sitl/physics.py put in place of it), not before."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    root = Path(compiled_loop.__file__).resolve().parents[1]
    for script, arg in ((CACHE_FILL, env["NUMBA_CACHE_DIR"]), (CACHE_CHECK, str(tmp_path))):
        done = subprocess.run([sys.executable, "-c", textwrap.dedent(script), arg], cwd=root, env=env,
                              capture_output=True, text=True, timeout=120, check=False)
        assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def test_one_design_flies_many_plants_each_as_fly_compiled_flies_it():
    """A sweep designs a controller once per flight and flies every run's plant with it: each flight is the one
    fly_compiled flies alone, whatever flew before it with the same design."""
    from sitl.compiled_loop import design_flight, fly_designed

    design = design_flight("lqg", HOP, P, settle_s=0.5)
    plants = [{"mass_scale": 1.3, "seed": 1}, {"env": Environment(gust_std_n=0.2), "seed": 2},
              {"mass_scale": 1.3, "seed": 1}]
    flown = [fly_designed(design, noise=SensorNoise(), **plant) for plant in plants]
    for plant, result in zip(plants, flown, strict=True):
        alone = fly_compiled("lqg", HOP, P, noise=SensorNoise(), settle_s=0.5, **plant)
        assert_same_flight(alone, result)
    assert_same_flight(flown[0], flown[2])
