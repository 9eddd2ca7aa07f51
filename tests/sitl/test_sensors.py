import math

import numpy as np
import pytest

from flightstack.model.attitude import quat_from_euler, quat_multiply, rotation_from_quat
from flightstack.params import VehicleParams
from sitl.plant import Plant
from sitl.sensors import SensorModel, SensorNoise

P = VehicleParams()


def test_noiseless_sensors_report_the_truth():
    plant = Plant(P)
    plant.reset(pos=(1.0, 2.0, 3.0), vel=(0.1, 0.2, 0.3), quat=quat_from_euler(np.array([0.2, 0.1, -0.4])),
                body_rate=(0.5, -0.2, 0.1), rotor_speed=[200.0] * 4)
    s = SensorModel(SensorNoise.off(), np.random.default_rng(0)).sample(plant)
    assert np.allclose(s.pos, plant.pos) and np.allclose(s.vel, plant.vel)
    assert np.allclose(s.quat, plant.quat) and np.allclose(s.gyro, plant.body_rate)
    # specific force: thrust / m along body z
    assert np.allclose(s.accel, [0, 0, P.thrust_coeff_n_s2 * 4 * 200.0**2 / P.mass_kg], atol=1e-12)


def test_accelerometer_reads_g_at_rest_and_zero_in_free_fall():
    rng = np.random.default_rng(0)
    model = SensorModel(SensorNoise.off(), rng)
    plant = Plant(P)
    plant.reset(quat=quat_from_euler(np.array([0.0, 0.0, 1.0])))
    assert np.allclose(model.sample(plant).accel, [0, 0, P.gravity_m_s2])
    plant.reset(pos=(0.0, 0.0, 100.0), quat=quat_from_euler(np.array([0.3, 0.2, 1.0])))
    plant.step(np.zeros(4), 1000)
    assert np.allclose(model.sample(plant).accel, 0.0, atol=1e-12)


def test_noise_statistics_match_the_settings():
    noise = SensorNoise()
    plant = Plant(P)
    plant.reset(pos=(0.0, 0.0, 1.0), rotor_speed=[P.omega_hover_rad_s] * 4)
    model = SensorModel(noise, np.random.default_rng(7))
    samples = [model.sample(plant) for _ in range(4000)]
    pos = np.array([s.pos for s in samples]) - plant.pos
    gyro = np.array([s.gyro for s in samples]) - model.gyro_bias
    assert np.std(pos, axis=0) == pytest.approx([noise.pos_std_m] * 3, rel=0.1)
    assert np.std(gyro, axis=0) == pytest.approx([noise.gyro_std_rad_s] * 3, rel=0.1)
    angles = [math.acos(min(1.0, (np.trace(rotation_from_quat(s.quat).T @ rotation_from_quat(plant.quat)) - 1) / 2))
              for s in samples]
    # the angle of a 3-D Gaussian rotation vector has rms sqrt(3) sigma
    assert math.sqrt(np.mean(np.square(angles))) == pytest.approx(math.sqrt(3) * noise.att_std_rad, rel=0.1)
    assert np.allclose(np.mean(gyro, axis=0), 0.0, atol=3 * noise.gyro_std_rad_s / math.sqrt(4000) * 2)


def test_same_seed_same_stream():
    plant = Plant(P)
    a = SensorModel(SensorNoise(), np.random.default_rng(5)).sample(plant)
    b = SensorModel(SensorNoise(), np.random.default_rng(5)).sample(plant)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.accel, b.accel)


def test_bad_noise_setting_is_refused():
    with pytest.raises(ValueError, match="pos_std_m"):
        SensorNoise(pos_std_m=-1.0)


def _numpy_sample(model: SensorModel, plant: Plant, rng: np.random.Generator):
    """The sample in numpy, written as the derivation reads (the implementation before the kernel):
    R^T (a + g e_z) + bias + noise, the attitude times a small rotation of a Gaussian rotation vector."""
    n = model.noise

    def draw(std):
        return rng.normal(0.0, std, 3) if std > 0 else np.zeros(3)

    R = rotation_from_quat(plant.quat)
    specific_force = R.T @ (plant.acceleration() + np.array([0.0, 0.0, P.gravity_m_s2]))
    dtheta = draw(n.att_std_rad)
    angle = float(np.linalg.norm(dtheta))
    q = plant.quat
    if angle > 0:
        q = quat_multiply(q, np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * dtheta / angle]))
    gyro = plant.body_rate + model.gyro_bias + draw(n.gyro_std_rad_s)
    accel = specific_force + model.accel_bias + draw(n.accel_std_m_s2)
    pos, vel = plant.pos + draw(n.pos_std_m), plant.vel + draw(n.vel_std_m_s)
    return gyro, accel, pos, vel, q, plant.body_rate + draw(n.rate_std_rad_s)


@pytest.mark.parametrize("noise", [SensorNoise(), SensorNoise.off(), SensorNoise(att_std_rad=0.0, vel_std_m_s=0.0)],
                         ids=["default", "off", "some off"])
def test_the_compiled_sample_is_the_numpy_formula_bit_for_bit(noise):
    """Over flying, tumbling and resting states: the same numbers to the last bit, and the same draws taken from
    the generator (the streams stay in step, so a seed flies the flight it flew before the kernel)."""
    state = np.random.default_rng(11)
    plant = Plant(P)
    for k in range(300):
        on_ground = k % 10 == 0
        quat = state.normal(size=4) * (1.0 + 1e-9 * state.normal())  # not quite unit, as after an integrator step
        plant.reset(pos=(*state.normal(size=2), 0.0 if on_ground else 1.0 + state.random()), vel=state.normal(size=3),
                    quat=quat / np.linalg.norm(quat), body_rate=state.normal(size=3),
                    rotor_speed=state.uniform(0.0, P.omega_max_rad_s, 4))
        plant.x[6:10] *= 1.0 + 1e-12 * state.normal()
        model = SensorModel(noise, np.random.default_rng(k))
        reference = SensorModel(noise, np.random.default_rng(k))
        got = model.sample(plant)
        want = _numpy_sample(reference, plant, reference.rng)
        for name, a, b in zip(("gyro", "accel", "pos", "vel", "quat", "body_rate"),
                              (got.gyro, got.accel, got.pos, got.vel, got.quat, got.body_rate), want):
            assert np.array_equal(a, b), (k, name, a - b)
        assert model.rng.random() == reference.rng.random()


def test_scaled_noise_multiplies_the_white_noises_and_the_biases_apart():
    base = SensorNoise()
    s = base.scaled(white=2.0, bias=0.5)
    assert s.pos_std_m == 2 * base.pos_std_m and s.gyro_std_rad_s == 2 * base.gyro_std_rad_s
    assert s.att_std_rad == 2 * base.att_std_rad and s.accel_std_m_s2 == 2 * base.accel_std_m_s2
    assert s.gyro_bias_std_rad_s == 0.5 * base.gyro_bias_std_rad_s
    assert s.accel_bias_std_m_s2 == 0.5 * base.accel_bias_std_m_s2
    assert base.scaled(white=0.0, bias=0.0) == SensorNoise.off()
    with pytest.raises(ValueError, match="white"):
        base.scaled(white=-1.0)
