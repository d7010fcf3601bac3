import math

import gymnasium as gym
import numpy as np
import pytest

from delfly_gym import DISTURBANCES_OFF, ENV_ID
from delfly_gym.plant.battery import BatteryParams, battery_step, open_circuit_voltage
from delfly_gym.plant.dynamics import S_FLAP_HZ, S_SOC, S_VOLT
from delfly_gym.plant.simulator import PlantConfig, TunnelSimulator


@pytest.mark.parametrize("wind_speed_mps", [0.8, 1.2, 2.0, 2.4])
def test_open_loop_trim_hold_with_disturbances_off(wind_speed_mps):
    env = gym.make(ENV_ID, wind_speed_mps=wind_speed_mps, **DISTURBANCES_OFF).unwrapped
    env.reset(seed=0, options={"exact_trim": True})
    action = env.trim_action()
    for _ in range(150):  # 5 s
        _, _, terminated, truncated, info = env.step(action)
        assert not terminated
    assert np.linalg.norm(info["velocity_mps"]) < 0.003  # below a few mm/s
    assert np.linalg.norm(info["position_error_m"]) < 0.01


def test_battery_sags_over_a_three_minute_flight_and_the_flap_frequency_with_it():
    off = {k: v for k, v in DISTURBANCES_OFF.items() if k != "battery"}
    sim = TunnelSimulator(PlantConfig(wind_speed_mps=1.2, **off))
    rng = np.random.default_rng(0)
    sim.reset_vehicle(0, rng, exact_trim=True)  # then a constant throttle, as an open loop
    volts, freqs = [], []
    for k in range(180 * 30):
        sim.step()
        if k % 30 == 29:
            volts.append(sim.state[0, S_VOLT])
            freqs.append(sim.state[0, S_FLAP_HZ])
    assert volts[-1] < volts[0] - 0.08
    assert freqs[-1] < freqs[0] - 0.3
    assert np.all(np.diff(volts) < 0.0)  # monotone sag
    assert np.all(np.diff(freqs) < 1e-9)


def test_battery_model_hand_computed():
    p = BatteryParams()
    dt, i = 1.0, 0.4
    soc, v1, v = battery_step(0.8, 0.0, i, dt, p.capacity_mah, p.r0_ohm, p.r1_ohm, p.c1_f)
    assert soc == pytest.approx(0.8 - i * dt / (180 * 3.6))
    assert v1 == pytest.approx(p.r1_ohm * i * (1 - math.exp(-dt / (p.r1_ohm * p.c1_f))))
    assert v == pytest.approx(open_circuit_voltage(soc) - v1 - p.r0_ohm * i)
    assert open_circuit_voltage(1.0) == pytest.approx(4.20)
    assert open_circuit_voltage(0.0) == pytest.approx(3.27)


def test_compiled_and_python_stepping_agree_bit_for_bit():
    sims = [TunnelSimulator(PlantConfig(wind_speed_mps=1.2)) for _ in range(2)]
    for sim, compiled in zip(sims, (True, False), strict=True):
        rng = np.random.default_rng(5)
        sim.reset_vehicle(0, rng)
        for _ in range(20):
            sim.step(compiled=compiled)
    np.testing.assert_array_equal(sims[0].data.qpos, sims[1].data.qpos)
    np.testing.assert_array_equal(sims[0].state, sims[1].state)


def test_physics_rate_must_resolve_the_flapping():
    with pytest.raises(ValueError, match="physics_substeps"):
        PlantConfig(control_rate_hz=30.0, physics_substeps=4)
    PlantConfig(control_rate_hz=30.0, physics_substeps=11)  # 330 Hz >= 16 x 20 Hz


def test_disturbance_switches_are_effective():
    sim = TunnelSimulator(PlantConfig(**DISTURBANCES_OFF))
    rng = np.random.default_rng(0)
    sim.reset_vehicle(0, rng, exact_trim=True)
    f0, soc0 = sim.state[0, S_FLAP_HZ], sim.state[0, S_SOC]
    for _ in range(30):
        sim.step()
    assert sim.state[0, S_FLAP_HZ] == pytest.approx(f0, abs=1e-12)
    assert sim.state[0, S_SOC] == soc0  # battery off


def test_open_circuit_voltage_equals_numpy_interp_bit_for_bit():
    from delfly_gym.plant.battery import OCV_SOC, OCV_VOLT, open_circuit_voltage

    socs = np.concatenate([np.linspace(-0.1, 1.1, 20001), OCV_SOC, np.random.default_rng(0).uniform(0, 1, 10000)])
    ours = np.array([open_circuit_voltage(s) for s in socs])
    np.testing.assert_array_equal(ours, np.interp(np.clip(socs, 0.0, 1.0), OCV_SOC, OCV_VOLT))


def test_reset_state_from_its_drawn_numbers():
    """A reset takes four words from the generator to seed the vehicle's stream, then draws
    five uniforms and N_RESET_NORMALS normals from that stream; the turbulence filters start at
    the stationary draw of turbulence.stationary_turbulence_state and the attitude firmware at
    attitude.initial_attitude_state, the position offsets uniform in +-0.05 m."""
    import copy

    from delfly_gym.plant.attitude import N_ATT_STATE, initial_attitude_state
    from delfly_gym.plant.dynamics import S_ATT, S_TURB, P
    from delfly_gym.plant.simulator import N_RESET_NORMALS, N_RESET_UNIFORMS
    from delfly_gym.plant.streams import next_normal, next_uniform
    from delfly_gym.plant.turbulence import N_TURB_STATE, stationary_turbulence_state

    sim = TunnelSimulator(PlantConfig(wind_speed_mps=2.0))
    rng = np.random.default_rng(11)
    twin = copy.deepcopy(rng)
    init = sim.reset_vehicle(0, rng, position_offset_m=0.05)
    stream = twin.bit_generator.random_raw(4).reshape(1, 4)
    assert rng.random() == twin.random()  # the reset took exactly these words from the generator
    u = np.array([next_uniform(stream, 0) for _ in range(N_RESET_UNIFORMS)])
    z = np.array([next_normal(stream, 0) for _ in range(N_RESET_NORMALS)])
    np.testing.assert_array_equal(sim.stream[0], stream[0])  # the kernel goes on from here
    np.testing.assert_array_equal(init.position_m, -0.05 + 0.1 * u[:3])
    np.testing.assert_allclose(sim.position_m()[0], init.position_m, atol=1e-15)
    np.testing.assert_array_equal(init.velocity_mps, 0.02 * z[:3])
    c = sim.config
    expected = stationary_turbulence_state(
        sim._dryden, c.turbulence_intensity * c.wind_speed_mps, z[5 : 5 + N_TURB_STATE]
    )
    np.testing.assert_allclose(sim.state[0, S_TURB : S_TURB + N_TURB_STATE], expected, rtol=1e-14, atol=1e-18)
    trim = init.trim
    elev_cmd = (trim.elevator_rad - sim.plant[0, P["elevator_trim_rad"]]) / c.servo.limit_rad
    att = initial_attitude_state(init.attitude_rad[1], init.attitude_rad[2], elev_cmd, c.gains())
    np.testing.assert_allclose(sim.state[0, S_ATT : S_ATT + N_ATT_STATE], att, rtol=1e-14)


def test_precomputed_constants_follow_each_vehicles_lags():
    """The kernel's precomputed decay factors are the step functions' own expressions, also for
    domain-randomised vehicles whose lags differ (derive_plant after the randomisation)."""
    import math

    from delfly_gym.plant.dynamics import P

    sim = TunnelSimulator(PlantConfig(wind_speed_mps=1.2, domain_randomization=1.0), num_vehicles=3)
    for b in range(3):
        sim.reset_vehicle(b, np.random.default_rng(b))
    dt = sim.config.physics_dt_s
    assert len({float(sim.plant[b, P["servo_lag_s"]]) for b in range(3)}) == 3
    for b in range(3):
        pp = sim.plant[b]
        assert pp[P["servo_gain"]] == 1.0 - math.exp(-dt / pp[P["servo_lag_s"]])
        assert pp[P["servo_max_step_rad"]] == pp[P["servo_rate_limit_rad_s"]] * dt
        assert pp[P["motor_decay"]] == math.exp(-dt / pp[P["motor_lag_s"]])
        # the battery steps once per control period
        control_dt = sim.config.control_dt_s
        assert pp[P["battery_decay"]] == math.exp(-control_dt / (pp[P["battery_r1_ohm"]] * pp[P["battery_c1_f"]]))
