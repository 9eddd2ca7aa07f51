"""LQG (thesis 2.2): linearization, checks, designs, the Kalman filter, its tick flow, closed loop."""

import math

import numpy as np
import pytest

from flightstack.control import lqg
from flightstack.control.lqg import LQG, hover_jacobians, rhs, tracking_transform
from flightstack.control.pipeline import ControlPipeline
from flightstack.estimation import hover_kalman
from flightstack.estimation.hover_kalman import KalmanEstimator, state_from_vector
from flightstack.estimation.kalman import ReferencePoint, output_matrix, steady_state
from flightstack.messages import SensorData
from flightstack.model.attitude import euler_rate_matrix, quat_from_euler
from flightstack.model.flatness import FlatnessMap
from flightstack.model.mixer import Mixer
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from sitl.batch import run_closed_loop
from sitl.plant import Plant
from sitl.sensors import SensorModel, SensorNoise

P = VehicleParams()
RATE_HZ = 250.0
CTRL = LQG(P, RATE_HZ)


# --- linearization (2.24-2.28) -----------------------------------------------------------

def analytic_jacobians(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """(2.28) by hand for x = (xi, xi_dot, eta, eta_dot): x_dd = g theta, y_dd = -g phi, z_dd = dF/m,
    eta_dd = J^-1 tau."""
    g, m = p.gravity_m_s2, p.mass_kg
    A = np.zeros((12, 12))
    A[0:3, 3:6] = np.eye(3)
    A[3, 7] = g  # d(F sin th / m) / d theta at F = m g
    A[4, 6] = -g  # d(-F cos th sin ph / m) / d phi
    A[6:9, 9:12] = np.eye(3)
    B = np.zeros((12, 4))
    B[5, 0] = 1.0 / m  # d(F cos ph cos th / m - g) / dF  (docs/errata.md item 4: "- g", not "- m g")
    B[9, 1], B[10, 2], B[11, 3] = 1.0 / p.inertia_xx_kg_m2, 1.0 / p.inertia_yy_kg_m2, 1.0 / p.inertia_zz_kg_m2
    return A, B


def translational_226(p: VehicleParams, x, F, printed: bool) -> np.ndarray:
    """Rows 1-3 of (2.26): as printed (- m g) or corrected by docs/errata.md item 4 (- g)."""
    phi, theta = x[6], x[7]
    last = p.mass_kg * p.gravity_m_s2 if printed else p.gravity_m_s2
    return np.array([F * math.sin(theta) / p.mass_kg, -F * math.cos(theta) * math.sin(phi) / p.mass_kg,
                     F * math.cos(phi) * math.cos(theta) / p.mass_kg - last])


def test_numerical_jacobians_equal_the_analytic_228_with_errata_4():
    A, B = hover_jacobians(P)
    A_ref, B_ref = analytic_jacobians(P)
    assert np.allclose(A, A_ref, atol=1e-6) and np.allclose(B, B_ref, rtol=1e-7, atol=1e-9)
    # the trim (2.27) is an equilibrium of the model and of (2.26) with docs/errata.md item 4, not of (2.26) as printed
    x0, u0 = np.zeros(12), np.array([P.weight_n, 0.0, 0.0, 0.0])
    assert np.allclose(rhs(P, x0, u0), 0.0, atol=1e-12)
    assert np.allclose(translational_226(P, x0, P.weight_n, printed=False), 0.0, atol=1e-12)
    assert abs(translational_226(P, x0, P.weight_n, printed=True)[2]) > 5.0


def test_at_a_hover_with_yaw_only_b_changes_and_the_yaw_map_restores_it():
    psi = 1.0
    A0, B0 = hover_jacobians(P)
    A1, B1 = hover_jacobians(P, yaw=psi)
    assert np.allclose(A1, A0, atol=1e-6)
    W = euler_rate_matrix(0.0, psi)
    assert np.allclose(B1[9:, 1:], np.linalg.solve(W, np.linalg.inv(P.inertia_kg_m2)), rtol=1e-6)
    assert not np.allclose(B1[9:, 1:], B0[9:, 1:], rtol=0.1)  # (2.28) alone is wrong at psi != 0
    assert np.allclose(B1[:, 1:], B0[:, 1:] @ CTRL.yaw_map(psi), rtol=1e-6, atol=1e-9)


# --- checks and designs (2.2.2, LQR, T) ----------------------------------------------------

def test_ranks_are_full():
    assert np.linalg.matrix_rank(lqg.ct.ctrb(CTRL.A9, CTRL.B9)) == 9
    assert np.linalg.matrix_rank(lqg.ct.obsv(CTRL.A9, lqg.C9)) == 9
    assert np.linalg.matrix_rank(lqg.ct.obsv(CTRL.A_aug, output_matrix())) == 12


def test_construction_refuses_a_deficient_model(monkeypatch):
    real = hover_jacobians

    def no_yaw_torque(params, yaw=0.0, step=1e-6):
        A, B = real(params, yaw, step)
        B[:, 3] = 0.0
        return A, B

    monkeypatch.setattr(lqg, "hover_jacobians", no_yaw_torque)
    with pytest.raises(ValueError, match="ctrb"):
        LQG(P, RATE_HZ)
    monkeypatch.setattr(lqg, "hover_jacobians", real)
    monkeypatch.setattr(lqg, "output_matrix", lambda: np.hstack([np.zeros((9, 3)), np.eye(9)]))  # no position
    with pytest.raises(ValueError, match="obsv"):
        LQG(P, RATE_HZ)


def test_discrete_closed_loops_are_stable():
    assert CTRL.lqr.spectral_radius < 1.0  # A_9d - B_9d K (dlqr_zoh)
    assert np.max(np.abs(CTRL.tracking_poles)) < 1.0  # the real loop: A~d - B~d K T
    with pytest.raises(ValueError, match="k_ref"):
        LQG(P, RATE_HZ, k_ref=20.0)  # the thesis's warning: too large a k endangers stability


def test_t_follows_v_ref_and_the_printed_sign_would_be_unstable():
    rng = np.random.default_rng(3)
    k = 2.0
    x, xr = rng.normal(size=12), rng.normal(size=12)
    d = x - xr
    v_ref = xr[3:6] + k * (xr[0:3] - x[0:3])  # xi_d_dot + k (xi_d - xi)
    expected = np.concatenate([x[3:6] - v_ref, d[6:9], d[9:12]])  # (2.40)
    assert np.allclose(tracking_transform(k) @ d, expected)
    printed = tracking_transform(k)
    printed[0:3, 0:3] *= -1.0  # T as printed: -k I
    Ad, Bd = lqg.zoh(CTRL.A_aug, CTRL.B_aug, CTRL.period_s)
    assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ CTRL.K @ printed))) > 1.0


def test_on_the_reference_it_commands_the_reference_wrench():
    ref = FlatnessMap(P).reference(Sinusoid().sample(1.1))
    x = np.concatenate([ref.sample.pos, ref.sample.vel, ref.euler, ref.euler_rate])
    state = state_from_vector(x, 0)
    thrust, torque = LQG(P, RATE_HZ).control(state, ref)
    assert thrust == pytest.approx(ref.thrust, rel=1e-12) and np.allclose(torque, ref.torque, atol=1e-12)


# --- the Kalman filter (2.42) ---------------------------------------------------------------

def test_stationary_filter_is_stable_and_the_filter_converges_to_it():
    f = LQG(P, RATE_HZ).estimator().filter
    Ad, _, Qd = f.model(f.period_usec)
    P_inf, K = steady_state(Ad, f.C, Qd, f.kf.R)
    assert np.max(np.abs(np.linalg.eigvals((np.eye(12) - K @ f.C) @ Ad))) < 1.0
    f.initialize(np.zeros(12), np.eye(12), ReferencePoint.hover(np.zeros(3), 0.0, P.weight_n), 0)
    for _ in range(3000):
        f.time_update(np.zeros(4), f.period_usec)
        f.measurement_update(np.zeros(9))
    assert np.allclose(f.kf.P_prior, P_inf, rtol=1e-6, atol=1e-12)
    assert np.allclose(f.kf.K, K, rtol=1e-6, atol=1e-9)


def _filters():
    """The LQG's steady filter and its time-varying one (filterpy), on one model."""
    steady, varying = LQG(P, RATE_HZ).estimator().filter, LQG(P, RATE_HZ, kalman="time-varying").estimator().filter
    assert steady.steady and not varying.steady
    return steady, varying


def test_the_steady_filter_has_the_gain_filterpys_filter_converges_to():
    steady, varying = _filters()
    varying.initialize(np.zeros(12), np.eye(12), ReferencePoint.hover(np.zeros(3), 0.0, P.weight_n), 0)
    for _ in range(3000):
        varying.time_update(np.zeros(4), varying.period_usec)
        varying.measurement_update(np.zeros(9))
    assert np.allclose(steady.kf.K, varying.kf.K, rtol=1e-6, atol=1e-9)
    assert np.allclose(steady.covariance, varying.covariance, rtol=1e-6, atol=1e-12)  # the stationary posterior


def test_on_the_same_measurements_the_steady_and_the_time_varying_estimates_meet():
    """From one start and one noisy measurement sequence (with inputs), the estimates differ while the
    time-varying gain settles from its initial covariance and then agree: the gain is all that differs."""
    steady, varying = _filters()
    rng = np.random.default_rng(5)
    ref = ReferencePoint.hover(np.array([1.0, -2.0, 3.0]), 0.3, P.weight_n)
    x0 = ref.x + rng.normal(0.0, 0.05, 12)
    P0 = np.diag(np.concatenate([np.diag(steady.kf.R), np.full(3, 0.05**2)]))
    for f in (steady, varying):
        f.initialize(x0, P0, ref, 0)
    gaps = []
    for k in range(2500):
        du = rng.normal(0.0, [0.3, 0.005, 0.005, 0.002])
        y = ref.x[:9] + rng.normal(0.0, np.sqrt(np.diag(steady.kf.R)))
        for f in (steady, varying):
            f.time_update(du, f.period_usec)
            f.measurement_update(y)
        gaps.append(np.max(np.abs(steady.mean - varying.mean)))
    assert gaps[0] > 1e-4  # a different gain at the start: different estimates
    assert max(gaps[-100:]) < 1e-9 * max(gaps[:10]) + 1e-12


def test_the_lqg_refuses_an_unknown_filter():
    with pytest.raises(ValueError, match="kalman must be one of steady, time-varying"):
        LQG(P, RATE_HZ, kalman="extended")


def test_filter_on_a_noisy_hover_beats_the_raw_measurement():
    rng = np.random.default_rng(7)
    plant = Plant(P, rng=rng)
    sensors = SensorModel(SensorNoise(), rng)
    hover = Sinusoid(amplitude_m=(0.0, 0.0, 0.0), yaw_amplitude_rad=0.0, yaw0_rad=0.0, duration=4.0)
    ctrl = LQG(P, RATE_HZ)
    pipeline = ControlPipeline.following(ctrl, hover, tail_s=1.0)
    assert isinstance(pipeline.estimator, KalmanEstimator)
    estimates = []
    estimate = pipeline.estimator.estimate

    def recorded(m):
        estimates.append(estimate(m))
        return estimates[-1]

    pipeline.estimator.estimate = recorded
    start = hover.sample(0.0)
    plant.reset(pos=start.pos, rotor_speed=[P.omega_hover_rad_s] * 4)
    pipeline.reset(pipeline.estimator.estimate(sensors.sample(plant)), (P.weight_n, np.zeros(3)))
    cmd = pipeline.mixer.allocate(P.weight_n, np.zeros(3)).rotor_speed
    est_err, meas_err, vel_est_err, vel_meas_err = [], [], [], []
    for k in range(1000):
        truth_pos, truth_vel = plant.pos, plant.vel
        m = sensors.sample(plant)
        command = pipeline.tick(m)
        if k >= 125:
            est_err.append(estimates[-1].pos - truth_pos)
            meas_err.append(m.pos - truth_pos)
            vel_est_err.append(estimates[-1].vel - truth_vel)
            vel_meas_err.append(m.vel - truth_vel)
        plant.step(cmd, pipeline.period_usec)
        cmd = command.rotor_speed
    est_std, meas_std = np.std(est_err, axis=0), np.std(meas_err, axis=0)
    assert np.all(est_std < 0.5 * meas_std), (est_std, meas_std)
    assert np.all(np.std(vel_est_err, axis=0) < np.std(vel_meas_err, axis=0))
    assert np.linalg.norm(plant.pos - start.pos) < 0.03


def _measurement(ref, t_usec: int, rng) -> SensorData:
    s = ref.sample
    return SensorData(t_usec, np.zeros(3), np.zeros(3), s.pos + rng.normal(0, 0.01, 3), s.vel + rng.normal(0, 0.05, 3),
                      quat_from_euler(ref.euler + rng.normal(0, 0.01, 3)), ref.body_rate)


def test_one_time_update_per_tick_with_or_without_predict_and_predict_leaves_the_posterior():
    """Same measurements and applied wrenches: the estimator with ``predict`` called every tick and the one
    without it must hold the same posterior; ``predict`` is the next time update's mean."""
    traj = Sinusoid(duration=3.0)
    flat = FlatnessMap(P)
    mixer = Mixer(P)
    ctrl = LQG(P, RATE_HZ)
    on, off = ctrl.estimator(), ctrl.estimator()
    assert on.filter is not off.filter  # each estimator its own filter
    period = ctrl.period_usec
    rng = np.random.default_rng(11)
    ref0 = flat.reference(traj.sample(0.0))
    first = _measurement(ref0, 0, rng)
    applied = (P.weight_n, np.zeros(3))
    for e in (on, off):
        e.reset(e.estimate(first), applied)
    predicted = None
    for k in range(300):
        m = _measurement(flat.reference(traj.sample(k * period * 1e-6)), k * period, rng)
        est_on, est_off = on.estimate(m), off.estimate(m)
        assert np.allclose(est_on.pos, est_off.pos, atol=1e-12) and np.allclose(est_on.euler_rate, est_off.euler_rate,
                                                                                 atol=1e-10)
        if predicted is not None:  # predict at tick k-1 was the mean of this tick's time update
            prior = on.filter.ref.x + on.filter.kf.x_prior
            assert np.allclose(predicted, prior, atol=1e-7)
        posterior = on.filter.kf.x.copy(), on.filter.kf.P.copy()
        p1 = on.predict(est_on, applied, ctrl.period_s)
        p2 = on.predict(est_on, applied, ctrl.period_s)
        assert np.array_equal(on.filter.kf.x, posterior[0]) and np.array_equal(on.filter.kf.P, posterior[1])
        assert np.array_equal(p1.pos, p2.pos) and p1.time_usec == m.time_usec + period
        predicted = np.concatenate([p1.pos, p1.vel, p1.euler, p1.euler_rate])
        ref = flat.reference(traj.sample((k + 1) * period * 1e-6))
        w_on, w_off = ctrl.control(est_on, ref), ctrl.control(est_off, ref)
        out = mixer.allocate(*w_on)
        applied = (out.thrust, out.torque)
        for e in (on, off):
            e.applied(m.time_usec + period, applied, ref)
        assert w_on[0] == pytest.approx(w_off[0], abs=1e-9)


def test_the_filter_uses_the_wrench_it_is_told_was_applied_and_the_start_wrench_before_any():
    """Two estimators from one start on the same measurements: told different applied thrusts, their
    estimates part by the time update's B_d du (and only after the report's time); before any report the
    wrench given to ``reset`` is the input."""
    ctrl = LQG(P, RATE_HZ)
    period = ctrl.period_usec
    ref = FlatnessMap(P).reference(Sinusoid(amplitude_m=(0.0, 0.0, 0.0), yaw_amplitude_rad=0.0).sample(0.0))
    rng = np.random.default_rng(3)
    ms = [_measurement(ref, k * period, rng) for k in range(3)]
    hover, stopped = (P.weight_n, np.zeros(3)), (0.0, np.zeros(3))
    a, b, c = ctrl.estimator(), ctrl.estimator(), ctrl.estimator()
    for e, start in ((a, hover), (b, hover), (c, stopped)):
        e.reset(e.estimate(ms[0]), start)
        e.applied(period, hover if e is not b else (P.weight_n + 1.0, np.zeros(3)), ref)
    ea, eb, ec = (e.estimate(ms[1]) for e in (a, b, c))
    assert np.array_equal(ea.pos, eb.pos)  # over [0, t1] both held the start wrench
    _, Bd, _ = a.filter.model(period)
    K = a.filter.kf.K
    dv_c = ((np.eye(12) - K @ a.filter.C) @ Bd[:, 0] * -P.weight_n)[5]  # the stopped start: du_F = -m g
    assert ec.vel[2] - ea.vel[2] == pytest.approx(dv_c, rel=1e-9)
    ea, eb = a.estimate(ms[2]), b.estimate(ms[2])
    dv_b = ((np.eye(12) - K @ a.filter.C) @ Bd[:, 0] * 1.0)[5]  # 1 N more held over [t1, t2]
    gap = eb.vel[2] - ea.vel[2]
    assert dv_b > 0 and gap == pytest.approx(dv_b, rel=1e-6)


@pytest.mark.parametrize("kalman", ["steady", "time-varying"])
def test_reset_starts_the_filter_at_the_state(kalman):
    """At the state given; the time-varying filter with the initial covariance, the steady one with its
    stationary posterior (its gain does not depend on a start)."""
    c = LQG(P, RATE_HZ, kalman=kalman)
    e = c.estimator()
    ref = FlatnessMap(P).reference(Sinusoid().sample(0.7))
    x = np.concatenate([ref.sample.pos, ref.sample.vel, ref.euler, ref.euler_rate])
    e.reset(state_from_vector(x, 1234), (P.weight_n, np.zeros(3)))
    assert e.filter.time_usec == 1234 and np.allclose(e.filter.mean, x, atol=1e-12)
    if kalman == "time-varying":
        assert np.allclose(e.filter.covariance, c.initial_covariance())
    else:
        Ad, _, Qd = e.filter.model(c.period_usec)
        P_prior, K = steady_state(Ad, e.filter.C, Qd, c.R_meas)
        assert np.allclose(e.filter.covariance, (np.eye(12) - K @ e.filter.C) @ P_prior)


# --- closed loop ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["spiral4", "linear63_40"])
def test_tracks_within_the_acceptance_with_default_noise(flights, name):
    s = run_closed_loop("lqg", flights[name], P).summary()
    assert s["completed"], s["reason"]
    assert s["rmse_m"] <= 0.15  # issue acceptance
    assert s["rmse_m"] <= 0.02  # what it does (about 4.5 mm): a regression guard


def test_with_50_percent_more_mass_and_inertia_it_completes_with_an_altitude_offset(flights):
    """Thesis 4.1.3-4.1.4 and docs/errata.md item 9: no integral action; the missing thrust dF = 0.5 m g needs a
    position error, e_z = -dF / (K_F,vz k) with the regulator's vertical-velocity gain."""
    r = run_closed_loop("lqg", flights["spiral4"], P, mass_scale=1.5, inertia_scale=1.5)
    s = r.summary()
    assert s["completed"], s["reason"]
    dz = r.pos_m[-1, 2] - r.ref_pos_m[-1, 2]
    predicted = -0.5 * P.weight_n / (CTRL.K[0, 2] * CTRL.k_ref[2])
    assert dz < -0.05 and abs(dz - predicted) < 0.25 * abs(predicted), (dz, predicted)
    assert np.linalg.norm(r.pos_m[-1, :2] - r.ref_pos_m[-1, :2]) < 0.03  # low, but on x and y


def test_delay_compensation_lowers_the_error_at_6_m_s(flights):
    on = run_closed_loop("lqg", flights["spiral6"], P, delay_compensation=True).summary()
    off = run_closed_loop("lqg", flights["spiral6"], P, delay_compensation=False).summary()
    assert on["completed"] and off["completed"] and on["rmse_m"] < off["rmse_m"]


def test_hovers_facing_north_only_with_the_yaw_map(monkeypatch):
    hover = Sinusoid(amplitude_m=(0.0, 0.0, 0.0), yaw_amplitude_rad=0.0, yaw0_rad=math.pi / 2, duration=3.0)
    s = run_closed_loop("lqg", hover, P, settle_s=1.0).summary()
    assert s["completed"] and s["max_error_m"] < 0.03
    # (2.28) at psi = 0 used as it is, in the law and in the filter's input
    monkeypatch.setattr(LQG, "map_yaw", staticmethod(lambda yaw: 0.0))
    monkeypatch.setattr(hover_kalman, "yaw_map", lambda inertia, inertia_inv, yaw: np.eye(3))
    bare = run_closed_loop("lqg", hover, P, settle_s=1.0).summary()
    assert not bare["completed"] or bare["max_error_m"] > 0.3
