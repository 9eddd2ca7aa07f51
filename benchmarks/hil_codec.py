"""The HIL messages through pymavlink and through the compiled codec: ``python -m benchmarks.hil_codec [--n N]``.

After ``hil_codec.warm()`` (its time printed first), for each of HIL_SENSOR, ODOMETRY, HIL_GPS and
HIL_ACTUATOR_CONTROLS, with the values ``link/hil.py`` sends (a hovering vehicle's sample, a GPS fix, four
rotor commands): the median and 99th percentile [us] of N single calls each of pymavlink's ``msg.pack(mav)``,
the compiled encoder's method, pymavlink's ``parse_buffer`` of the one frame, and the compiled ``scan`` and
decode of it. Each call is timed alone (``perf_counter_ns`` around it, which adds some 0.1 us), the four
kinds of call interleaved, with the garbage collector on, as in the loop. Measures; asserts nothing.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flightstack.estimation.noise import SensorNoise
from flightstack.link import hil_codec
from flightstack.link.hil import actuator_message, gps_message, new_link, odometry_covariances, sensor_messages
from flightstack.messages import BaroSample, GpsFix, SensorData


def hil_messages() -> list:
    """pymavlink messages of the four kinds, as the sitl and the vehicle build them."""
    sample = SensorData(12_345_678, np.array([0.01, -0.02, 0.003]), np.array([0.05, -0.04, 9.81]),
                        np.array([1.0, 2.0, -3.0]), np.array([0.1, -0.2, 0.05]), np.array([0.9999, 0.0, 0.0, 0.01]),
                        np.array([0.01, 0.02, -0.03]), mag=np.array([0.21, 0.01, -0.42]),
                        baro=BaroSample(1013.25, 120.0, 15.0))
    hil, odometry = sensor_messages(sample, odometry_covariances(SensorNoise()))
    fix = GpsFix(12_300_000, 3, 47.397742, 8.545594, 488.0, np.array([1.0, -0.5, 0.1]), 0.7, 1.1, 12)
    actuators = actuator_message(np.array([500.0, 510.0, 505.0, 495.0]), 1000.0, 12_345_678, armed=True,
                                 lockstep=True)
    return [hil, odometry, gps_message(fix), actuators]


def percentiles(ns: list[int]) -> tuple[float, float]:
    """(median, 99th percentile) [us] of call times [ns]."""
    median, p99 = np.percentile(np.array(ns, dtype=float), [50, 99])
    return median / 1000.0, p99 / 1000.0


def measure(msg, n: int) -> dict[str, tuple[float, float]]:
    """The four call kinds on ``msg``, ``n`` times each, interleaved: name -> (median, p99) [us]."""
    sender, receiver = new_link(1, 200), new_link(1, 1)
    encoder = hil_codec.HilEncoder(1, 200)
    fields = [getattr(msg, name) for name in msg.fieldnames]
    encode = getattr(encoder, msg.msgname.lower())
    decode = hil_codec.DECODERS[type(msg).id]
    frame = msg.pack(sender)
    if encode(*fields) != frame or len(receiver.parse_buffer(frame)) != 1:
        raise RuntimeError(f"{msg.msgname}: the compiled frame is not pymavlink's")  # a benchmark of wrong code
    clock = time.perf_counter_ns
    times: dict[str, list[int]] = {"pack": [], "encode": [], "parse": [], "scan+decode": []}
    for _ in range(n):
        t0 = clock()
        msg.pack(sender)
        t1 = clock()
        encode(*fields)
        t2 = clock()
        receiver.parse_buffer(frame)
        t3 = clock()
        for msgid, start, _ in hil_codec.scan(frame):
            decode(frame, start)
        t4 = clock()
        for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            times[key].append(dt)
    return {key: percentiles(ns) for key, ns in times.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.hil_codec", description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20000, help="calls of each kind per message (default 20000)")
    args = parser.parse_args(argv)
    print(f"hil_codec.warm(): {hil_codec.warm():.3f} s; {args.n} calls each, median / p99 [us]")
    columns = ("pymavlink pack", "compiled encode", "pymavlink parse", "compiled scan+decode")
    print(f"{'message':<22}" + "".join(f"{c:>22}" for c in columns) + f"{'speedup enc/dec':>17}")
    for msg in hil_messages():
        r = measure(msg, args.n)
        cells = "".join(f"{f'{r[k][0]:.2f} / {r[k][1]:.2f}':>22}" for k in r)
        speedup = f"{r['pack'][0] / r['encode'][0]:.1f}x / {r['parse'][0] / r['scan+decode'][0]:.1f}x"
        print(f"{msg.msgname:<22}{cells}{speedup:>17}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
