"""Where a lockstep tick goes: ``python -m benchmarks.tick_parts [--skip-lockstep]``.

In process, after the kernels are warm, the median of 5 repeats of 2000 calls [us] of each piece of one tick of the
two-process loop: the link's frame conversions (``sensor_fields``, ``sensor_data``, ``actuator_fields``,
``rotor_command``) and its frames (``HilLink.sensors`` / ``actuators`` / ``parse``); the sitl's tick (the sample, the
navigation sensors, the plant's 4 ms, the battery model, decoding the answer). Then the CPU time per tick of both
processes together in lockstep: the children's CPU time (``getrusage``) of a 10 s and a 40 s flight of ``sitl serve
--airborne --duration`` with ``flightstack run``, on one CPU, the difference over the ticks between them (the start-up
both flights share cancels). Measures; asserts nothing.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import timeit

import numpy as np


def _us(fn, number: int = 2000, repeat: int = 5) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def link_parts() -> dict[str, float]:
    from flightstack.estimation.noise import SensorNoise
    from flightstack.link import hil_codec
    from flightstack.link.hil import (
        HilLink,
        actuator_fields,
        odometry_covariances,
        rotor_command,
        sensor_data,
        sensor_fields,
    )
    from flightstack.messages import SensorData
    from flightstack.model.attitude import quat_from_euler

    hil_codec.warm()
    s = SensorData(123_456, np.array([0.01, -0.02, 0.3]), np.array([0.5, -0.4, 9.7]), np.array([1.0, 2.0, 3.0]),
                   np.array([1.0, -2.0, 0.5]), quat_from_euler(np.array([0.1, -0.2, 0.7])), np.array([0.2, -0.1, 0.05]))
    cov, w = odometry_covariances(SensorNoise()), np.array([200.0, 210.0, 190.0, 205.0])
    sitl, vehicle = HilLink(1, 200), HilLink(1, 1)
    down = sitl.sensors(s, cov)
    a, b = vehicle.parse(down)
    up = vehicle.actuators(w, 296.2, 123_456, armed=True, lockstep=True)
    (back,) = sitl.parse(up)
    return {
        "sensor_fields (SensorData -> HIL_SENSOR, ODOMETRY fields)": _us(lambda: sensor_fields(s, cov)),
        "HilLink.sensors (the fields and both frames)": _us(lambda: sitl.sensors(s, cov)),
        "HilLink.parse of the sensors' datagram": _us(lambda: vehicle.parse(down)),
        "sensor_data (the two messages -> SensorData)": _us(lambda: sensor_data(a, b)),
        "actuator_fields (rotor speeds -> fields)": _us(lambda: actuator_fields(w, 296.2, 123_456, armed=True,
                                                                                lockstep=True)),
        "HilLink.actuators (the fields and the frame)": _us(lambda: vehicle.actuators(w, 296.2, 123_456, armed=True,
                                                                                      lockstep=True)),
        "HilLink.parse of the answer": _us(lambda: sitl.parse(up)),
        "rotor_command (message -> rotor speeds)": _us(lambda: rotor_command(back, 296.2)),
    }


def sitl_parts() -> dict[str, float]:
    """The sitl's tick as ``sitl serve`` runs it by default (GPS, magnetometer, barometer and battery on)."""
    from flightstack.link import hil_codec
    from flightstack.link.hil import HilLink
    from flightstack.params import VehicleParams
    from sitl.battery import Battery
    from sitl.nav_sensors import NavSensors, NavSensorSettings
    from sitl.physics import warm_up
    from sitl.server import SitlServer
    from sitl.world import World

    warm_up()
    hil_codec.warm()
    p = VehicleParams()
    world = World(p, np.array([0.0, 0.0, 2.0]), 0.0, airborne=True, seed=0)
    nav = NavSensors(NavSensorSettings(home_lla=(47.397742, 8.545594, 488.0)), np.random.default_rng([0, 1]))
    server = SitlServer(world, port=0, nav=nav, battery=Battery(p))
    hover = np.full(4, p.omega_hover_rad_s)
    commands = [hover, hover + 1.0]  # a new command every tick, as in flight (a held one steps much faster)
    k = [0]

    def next_command():
        k[0] += 1
        return commands[k[0] % 2]

    answer = HilLink(1, 1).actuators(hover, p.omega_max_rad_s, 0, armed=True, lockstep=True)
    try:
        return {
            "World.sample (the IMU, pose and twist)": _us(world.sample),
            "NavSensors.step (GPS, magnetometer, barometer)": _us(lambda: nav.step(world.plant, world.sample())),
            "SitlServer._sample (all of the sample, encoded)": _us(server._sample),
            "SitlServer.link.parse + _rotors (the answer)": _us(lambda: server._rotors(server.link.parse(answer)[0])),
            "World.advance (the plant's 4 ms)": _us(lambda: world.advance(server.period_usec, next_command())),
            "Battery.step": _us(lambda: server.battery.step(0.004, world.plant.rotor_speed, world.plant.time_usec)),
            "SitlServer._advance (plant and battery)": _us(lambda: server._advance(next_command())),
        }
    finally:
        server.close()


def lockstep_cpu_per_tick_us() -> dict[str, float]:
    """CPU time per tick of the sitl and the vehicle together in lockstep [us] (module docstring)."""
    from sitl.processes import fly_both, lockstep_cpu

    cpu = ["--cpu", str(lockstep_cpu())]
    used, ticks = {}, {}
    for duration in (10, 40):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        done = fly_both(["--scenario", "spiral", "--airborne", "--duration", str(duration), *cpu],
                        ["--scenario", "spiral", "--controller", "successive", "--autostart", "--airborne",
                         "--sensor-timeout", "0.3", *cpu], timeout_s=300)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.sitl_code != 0:
            raise RuntimeError(f"sitl serve failed ({done.sitl_code}): {done.sitl_err[-500:]}")
        used[duration] = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        ticks[duration] = duration * 250
    return {"lockstep CPU per tick, both processes": (used[40] - used[10]) / (ticks[40] - ticks[10]) * 1e6}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.tick_parts", description=__doc__.splitlines()[0])
    parser.add_argument("--skip-lockstep", action="store_true", help="only the in-process parts")
    args = parser.parse_args(argv)
    rows = {**link_parts(), **sitl_parts()}
    if not args.skip_lockstep:
        rows.update(lockstep_cpu_per_tick_us())
    for label, us in rows.items():
        print(f"{label:<60} {us:8.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
