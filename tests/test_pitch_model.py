"""Car bodies that pitch (issue 24): ``maglev_sim.vehicle`` with ``consist.pitch`` against
things computed here, independently of the model's assembly:

* the plant's exact one-substep map (``Plant._ad`` = exp(A h)) against the mass, damping
  and stiffness matrices of heave + pitch + magnets written here as force balances (Newton's
  laws per body, each matrix column the force of a unit displacement / velocity), to 1e-9;
* the light-magnet, undamped limit against the closed-form bounce and pitch frequencies
  w_b^2 = sum k_e / m_s and w_th^2 = sum k_e x_n^2 / J, k_e = k_p k_s / (k_p + k_s), to 1e-3;
* the sign: a step that reaches the front magnets first lifts the nose (theta > 0), and
  the rear magnets' step brings it back.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from maglev_sim.consist import Consist
from maglev_sim.guideway_inputs import GuidewayInput, ScenarioConfig
from maglev_sim.parameters import ParameterError, RoughnessParameters, load_study_parameters
from maglev_sim.plant import Plant
from maglev_sim.vehicle import vehicle_matrices

TABLE1 = load_study_parameters().vehicle_sets["table1"]
PERIOD = 1.0e-3


def _eig_rel_error(got: np.ndarray, want: np.ndarray) -> float:
    cost = np.abs(got[:, None] - want[None, :])
    r, c = linear_sum_assignment(cost)
    return float(np.max(np.abs(got[r] - want[c]) / np.abs(want[c])))


def newton_forces(p, levers, half, n_cars, inertia, k_v, c_v, y, v):
    """Generalised forces on [y_p (M*N), y_s (M), theta (M)] at displacements y, velocities v
    (rigid guideway, no actuators): each spring and damper written as the force it puts on the
    two bodies it joins, the moments about each body's centre of mass."""
    n_per = len(levers)
    n = n_cars * n_per
    f = np.zeros(n + 2 * n_cars)
    yp, ys, th = y[:n], y[n:n + n_cars], y[n + n_cars:]
    vp, vs, om = v[:n], v[n:n + n_cars], v[n + n_cars:]
    for i in range(n_cars):
        for k in range(n_per):
            j = i * n_per + k
            x = levers[k]
            f[j] += -p.primary_stiffness * yp[j] - p.primary_damping * vp[j]           # magnet on the guideway
            link = (p.secondary_stiffness * (ys[i] + x * th[i] - yp[j])
                    + p.secondary_damping * (vs[i] + x * om[i] - vp[j]))               # tension of link j
            f[j] += link
            f[n + i] -= link
            f[n + n_cars + i] -= x * link                                            # its moment on the body
    for i in range(n_cars - 1):   # car i's rear end (x = -half) to car i+1's front end (x = +half)
        stretch = (ys[i] - half * th[i]) - (ys[i + 1] + half * th[i + 1])
        rate = (vs[i] - half * om[i]) - (vs[i + 1] + half * om[i + 1])
        force = k_v * stretch + c_v * rate
        f[n + i] -= force
        f[n + n_cars + i] -= (-half) * force
        f[n + i + 1] += force
        f[n + n_cars + i + 1] += half * force
    return f


def assembled_here(p, consist: Consist, inertia: float):
    """M, C, K of heave + pitch + magnets from ``newton_forces`` (columns of unit motions)."""
    levers = [0.5 * consist.car_length - x for x in consist.magnet_positions]
    nd = consist.n_magnets + 2 * consist.n_cars
    args = (p, levers, 0.5 * consist.body_length, consist.n_cars, inertia, consist.intercar_stiffness,
            consist.intercar_damping)
    k = np.zeros((nd, nd))
    c = np.zeros((nd, nd))
    for col in range(nd):
        e = np.zeros(nd)
        e[col] = 1.0
        k[:, col] = -newton_forces(*args, e, np.zeros(nd))
        c[:, col] = -newton_forces(*args, np.zeros(nd), e)
    m = np.diag([p.primary_mass] * consist.n_magnets + [p.secondary_mass] * consist.n_cars
                + [inertia] * consist.n_cars)
    return m, c, k


def first_order_eigs(m, c, k) -> np.ndarray:
    nd = m.shape[0]
    a = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    return np.linalg.eigvals(a)


def plant_of(p, consist: Consist, substeps: int = 10) -> Plant:
    gw = GuidewayInput(ScenarioConfig(kind="step", amplitude=0.0), 1.0, consist.magnet_offsets)
    return Plant(p, gw, PERIOD, substeps, consist=consist)


def plant_eigs(plant: Plant) -> np.ndarray:
    """Continuous eigenvalues of the plant's exact one-substep map: log(mu) / h."""
    return np.log(np.linalg.eigvals(plant._ad).astype(complex)) / plant.h


SYMMETRIC = (2.0, 6.0, 19.0, 23.0)   # magnets behind the front of a 25 m car: +-10.5, +-6.5 m


@pytest.mark.parametrize("cars, k_v, c_v, positions", [(1, 0.0, 0.0, SYMMETRIC), (3, 2.26e5, 2.0e4, SYMMETRIC),
                                                      (2, 2.26e5, 2.0e4, (1.0, 5.0, 12.0, 20.0))])
def test_plant_eigenvalues_match_an_independent_heave_pitch_assembly(cars, k_v, c_v, positions) -> None:
    consist = Consist(n_cars=cars, magnets_per_car=4, car_length=25.0, magnet_positions=positions,
                      intercar_stiffness=k_v, intercar_damping=c_v, pitch=True, body_length=24.0)
    p = TABLE1.per_magnet(4)
    inertia = p.secondary_mass * 24.0 ** 2 / 12.0
    want = first_order_eigs(*assembled_here(p, consist, inertia))
    got = plant_eigs(plant_of(p, consist))
    assert got.shape == want.shape == (2 * (4 * cars + 2 * cars),)
    assert _eig_rel_error(got, want) < 1e-9
    # a set pitch inertia is the one used
    consist_j = Consist(n_cars=cars, magnets_per_car=4, car_length=25.0, magnet_positions=positions,
                        intercar_stiffness=k_v, intercar_damping=c_v, pitch=True, body_length=24.0,
                        pitch_inertia=1.5e6)
    want_j = first_order_eigs(*assembled_here(p, consist_j, 1.5e6))
    assert _eig_rel_error(plant_eigs(plant_of(p, consist_j)), want_j) < 1e-9
    assert _eig_rel_error(want_j, want) > 1e-3   # and it matters


def test_light_magnets_give_the_closed_form_bounce_and_pitch_frequencies() -> None:
    n = 4
    p = TABLE1.per_magnet(n).replace(primary_mass=1.0e-2, primary_damping=0.0, secondary_damping=0.0)
    consist = Consist(n_cars=1, magnets_per_car=n, car_length=25.0, magnet_positions=SYMMETRIC, pitch=True,
                      body_length=25.0)
    x = 12.5 - np.array(SYMMETRIC)
    k_e = p.primary_stiffness * p.secondary_stiffness / (p.primary_stiffness + p.secondary_stiffness)
    inertia = p.secondary_mass * 25.0 ** 2 / 12.0
    w_bounce = np.sqrt(n * k_e / p.secondary_mass)
    w_pitch = np.sqrt(k_e * np.sum(x ** 2) / inertia)
    assert abs(w_bounce / w_pitch - 1) > 0.05        # two distinct modes to tell apart
    lam = plant_eigs(plant_of(p, consist, substeps=1))
    slow = np.sort(np.abs(lam.imag[lam.imag > 0]))[:2]
    got = {"bounce": slow[np.argmin(np.abs(slow - w_bounce))], "pitch": slow[np.argmin(np.abs(slow - w_pitch))]}
    assert got["bounce"] != got["pitch"]
    assert abs(got["bounce"] / w_bounce - 1) < 1e-3
    assert abs(got["pitch"] / w_pitch - 1) < 1e-3


def test_a_step_reaching_the_front_first_lifts_the_nose_then_brings_it_back() -> None:
    n, speed = 8, 100.0
    consist = Consist(n_cars=1, magnets_per_car=n, car_length=25.0, pitch=True, body_length=25.0)
    p = TABLE1.per_magnet(n)
    start, duration = 0.1, 4.0
    scenario = ScenarioConfig(kind="step", amplitude=1e-3, start_time=start,
                              roughness=RoughnessParameters(amplitude=1e-6, speed=speed))
    gw = GuidewayInput(scenario, duration + PERIOD, consist.magnet_offsets)   # delays offset / speed
    plant = Plant(p, gw, PERIOD, 10, consist=consist)
    theta, y_s = [], []
    for _ in range(int(duration / PERIOD)):
        plant.advance(np.zeros(n), np.zeros(n))
        t = plant.truth()
        theta.append(float(t.theta[0]))
        y_s.append(float(t.y_s[0]))
    theta = np.array(theta)
    time = (np.arange(theta.size) + 1) * PERIOD
    rear_arrives = start + float(consist.magnet_offsets[-1]) / speed
    before = theta[time < rear_arrives]
    assert before.max() > 1e-5 and before.min() > -1e-9          # nose up while only the front has risen
    peak = int(np.argmax(theta))
    assert time[peak] <= rear_arrives + 0.05
    assert theta[time > rear_arrives + 0.5].min() < 0.5 * theta[peak]  # the rear's step brings it back
    assert abs(theta[-1]) < 0.02 * theta[peak]                     # level again on the raised guideway
    assert abs(y_s[-1] / 1e-3 - 1) < 0.02                          # ... and raised with it


def test_pitch_is_refused_on_one_magnet_or_one_position() -> None:
    with pytest.raises(ParameterError, match="at least 2 magnets per car"):
        Consist(magnets_per_car=1, pitch=True, body_length=25.0)
    with pytest.raises(ParameterError, match="two or more positions"):
        Consist(magnets_per_car=3, magnet_positions=(5.0, 5.0, 5.0), pitch=True, body_length=25.0)
    with pytest.raises(ParameterError, match="body_length"):
        Consist(magnets_per_car=2, pitch=True)


def test_pitch_off_is_the_heave_model() -> None:
    consist = Consist(n_cars=2, magnets_per_car=4, intercar_stiffness=1e5, body_length=20.0, pitch_inertia=3.0)
    plain = Consist(n_cars=2, magnets_per_car=4, intercar_stiffness=1e5)
    p = TABLE1.per_magnet(4)
    a, b = vehicle_matrices(p, consist), vehicle_matrices(p, plain)
    assert np.array_equal(a.a, b.a) and np.array_equal(a.b, b.b) and a.a.shape == (20, 20)
