"""Bad input gets a clear error naming the argument (issue 13): constructor arguments, actions,
reset options, seeds and masks, for the single env, the vector env and the SB3 adapter."""

import numpy as np
import pytest

from delfly_gym.envs import DelFlyPositionHoldEnv, DelFlyPositionHoldVectorEnv
from delfly_gym.plant.attitude import AttitudeGains
from delfly_gym.sb3 import make_sb3_vec_env


@pytest.mark.parametrize(
    "kwargs",
    [
        {"wind_speed_mps": np.float32(2.0)},
        {"wind_speed_mps": np.int64(2)},
        {"physics_substeps": np.int64(16)},
        {"turbulence_intensity": np.float64(0.01)},
        {"episode_duration_s": np.float32(5.0)},
        {"initial_offset_m": np.float64(0.02)},
        {"reward_weights": {"piv": np.float32(2.0)}},
    ],
)
def test_numpy_scalars_are_accepted(kwargs):
    env = DelFlyPositionHoldEnv(**kwargs)
    assert all(type(v) is float for v in (env.config.wind_speed_mps, env.config.turbulence_intensity))
    assert type(env.config.physics_substeps) is int


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"wind_speed_mps": True}, "wind_speed_mps"),
        ({"sensor_noise": True}, "sensor_noise"),
        ({"physics_substeps": True}, "physics_substeps"),
        ({"physics_substeps": 16.5}, "physics_substeps"),
        ({"episode_duration_s": True}, "episode_duration_s"),
        ({"aero": "fitted"}, "aero"),
        ({"servo": None}, "servo"),
        ({"drive": 3}, "drive"),
        ({"attitude_gains": {}}, "attitude_gains"),
        ({"reward_weights": [1, 2]}, "reward_weights"),
        ({"render_width": 0}, "render_width"),
        ({"render_height": -5}, "render_height"),
        ({"render_width": 64.0}, "render_width"),
        ({"safety_box_m": "big"}, "safety_box_m"),
        ({"safety_box_m": (True, 1.0, 1.0)}, "safety_box_m"),
        ({"safety_box_m": (1.0, "1", 1.0)}, "safety_box_m"),
    ],
)
def test_bad_constructor_arguments_name_themselves(kwargs, named):
    with pytest.raises(ValueError, match=named):
        DelFlyPositionHoldEnv(**kwargs)


def test_num_envs_must_be_a_positive_integer():
    for bad in (True, 0, -1, 2.0, "4"):
        with pytest.raises(ValueError, match="num_envs"):
            DelFlyPositionHoldVectorEnv(num_envs=bad)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        ("abc", "action must be real numbers"),
        (np.array([0.1, 0.2, 0.3]) + 1j, "action must be real numbers"),
        ([0.1, 0.2], "action must have shape"),
        (np.zeros(4), "action must have shape"),
        (np.zeros((3, 1)), "action must have shape"),  # only a batch of one, (1, 3), is taken as (3,)
        (np.zeros((1, 1, 3)), "action must have shape"),
        ([0.0, float("nan"), 0.0], "action must be finite"),
        (np.array([np.inf, 0.0, 0.0], dtype=np.float16), "action must be finite"),
    ],
)
def test_bad_actions_raise_and_change_nothing(action, message):
    env = DelFlyPositionHoldEnv()
    env.reset(seed=0)
    before = env.sim.state.copy()
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env.sim.state, before)
    env.step(np.array([0.1, 0.0, 0.5], dtype=np.float16))  # other real dtypes are converted


def test_vector_and_sb3_actions():
    v = DelFlyPositionHoldVectorEnv(num_envs=3)
    v.reset(seed=0)
    v.step(np.zeros((3, 3), dtype=np.float16))  # converted, not "NotImplementedError: float16"
    for bad, message in (
        (np.zeros((3, 3)) + 0j, "actions must be real numbers"),
        (np.zeros(9), "actions must have shape \\(3, 3\\)"),
        (np.zeros((3, 2)), "actions must have shape"),
    ):
        with pytest.raises(ValueError, match=message):
            v.step(bad)
    sb3 = make_sb3_vec_env(num_envs=4, seed=0)
    sb3.reset()
    with pytest.raises(ValueError, match="actions must have shape \\(4, 3\\)"):
        sb3.step(np.zeros(12, dtype=np.float32))  # once reshaped silently


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ("garbage", "options must be a dict"),
        (42, "options must be a dict"),
        ({"exact_trim": "no"}, "exact_trim'\\] must be True or False"),
        ({"exact_trimm": True}, "options keys must be among"),
        ({"set_point_m": [0.0, 0.1]}, "set_point_m"),
    ],
)
def test_bad_reset_options(options, message):
    with pytest.raises(ValueError, match=message):
        DelFlyPositionHoldEnv().reset(seed=0, options=options)
    with pytest.raises(ValueError, match=message):
        DelFlyPositionHoldVectorEnv(num_envs=2).reset(seed=0, options=options)


def test_vector_seeds_and_masks():
    v = DelFlyPositionHoldVectorEnv(num_envs=3)
    for bad in (1.5, -1, True, [1, 2], [1, 2, "x"], "7"):
        with pytest.raises(ValueError, match="seed must be"):
            v.reset(seed=bad)
    obs, _ = v.reset(seed=10)
    for bad in ([True, False], [0, 2], np.array([1, 0, 1])):
        with pytest.raises(ValueError, match="reset_mask"):
            v.reset(options={"reset_mask": bad})
    same, _ = v.reset(options={"reset_mask": np.zeros(3, dtype=bool)})  # nothing to reset
    np.testing.assert_array_equal(same, obs)
    # sub-env i reset with an int seed s takes s + i, as Gymnasium's SyncVectorEnv
    part, _ = v.reset(seed=10, options={"reset_mask": np.array([False, False, True])})
    np.testing.assert_array_equal(part[2], obs[2])


def test_attitude_gains_per_row_must_be_gains():
    with pytest.raises(ValueError, match="attitude_gains"):
        DelFlyPositionHoldVectorEnv(num_envs=2, attitude_gains=[None, "x"])
    DelFlyPositionHoldVectorEnv(num_envs=2, attitude_gains=[None, AttitudeGains.for_wind_speed(2.0)])


@pytest.mark.parametrize(
    ("component", "field", "value", "named"),
    [
        ("drive", "offset_hz", float("nan"), "drive.offset_hz"),
        ("drive", "max_flap_hz", float("inf"), "drive.max_flap_hz"),  # once blamed physics_substeps
        ("battery_params", "r1_ohm", float("inf"), "battery_params.r1_ohm"),
        ("battery_params", "critical_voltage_v", float("nan"), "critical_voltage_v"),
        ("battery_params", "critical_voltage_v", -1.0, "critical_voltage_v"),
        ("battery_params", "low_voltage_v", 3.0, "low_voltage_v"),  # below the critical voltage
        ("servo", "pwm_min_us", float("nan"), "servo.pwm_min_us"),
        ("servo", "pwm_max_us", -3.0, "pwm_max_us"),
        ("ahrs", "heading_error_time_s", float("inf"), "ahrs.heading_error_time_s"),
        ("link", "uplink_rate_hz", float("nan"), "link.uplink_rate_hz"),
        ("attitude_gains", "ref_zeta", 0.0, "AttitudeGains.ref_zeta"),
        ("attitude_gains", "ref_omega_rad_s", float("nan"), "AttitudeGains.ref_omega_rad_s"),
    ],
)
def test_bad_component_parameters_name_their_field(component, field, value, named):
    import dataclasses
    import re

    from delfly_gym.plant.config import PlantConfig

    base = AttitudeGains.for_wind_speed(1.2) if component == "attitude_gains" else getattr(PlantConfig(), component)
    # the component's own check names Class.field; PlantConfig's names component.field
    with pytest.raises(ValueError, match=re.escape(named.split(".")[-1])):
        DelFlyPositionHoldEnv(**{component: dataclasses.replace(base, **{field: value})})


def test_parameters_without_a_steady_flight_say_so():
    import dataclasses

    from delfly_gym.plant.aero import AeroParams

    with pytest.raises(ValueError, match=r"no steady flight at 1\.2 m/s with these aero, airframe and drive"):
        DelFlyPositionHoldEnv(aero=dataclasses.replace(AeroParams.fitted(), thrust_f1_n_per_hz=-1.0))


def _component_classes():
    from delfly_gym.plant.actuators import AirframeParams, ServoParams
    from delfly_gym.plant.aero import AeroParams
    from delfly_gym.plant.battery import BatteryParams
    from delfly_gym.plant.drive import DriveParams
    from delfly_gym.plant.sensors import AhrsParams, LinkParams

    return {
        AeroParams: AeroParams.fitted(),
        AirframeParams: AirframeParams(),
        DriveParams: DriveParams(),
        ServoParams: ServoParams(),
        BatteryParams: BatteryParams(),
        AhrsParams: AhrsParams(),
        LinkParams: LinkParams(),
        AttitudeGains: AttitudeGains.for_wind_speed(1.2),
    }


@pytest.mark.parametrize("bad", ["x", None, True])
def test_every_numeric_component_field_refuses_a_non_number_by_name(bad):
    """A string, None or a bool in any number field of any component (every field whose default
    is a number, or a tuple of numbers) is a TypeError naming Class.field, not an arithmetic
    error from deep inside a check; None stays allowed where the default is None (the pitch
    offset), and a tuple field takes an array."""
    import dataclasses

    checked = 0
    for cls, base in _component_classes().items():
        for f in dataclasses.fields(base):
            default = getattr(base, f.name)
            if f.name == "pitch_offset_rad":  # a number or None (the tunnel speed's)
                assert dataclasses.replace(base, **{f.name: None}).pitch_offset_rad is None
                if bad is None:
                    continue
            elif not (
                (isinstance(default, (int, float)) and not isinstance(default, bool))
                or (isinstance(default, tuple) and all(isinstance(v, float) for v in default))
            ):
                continue
            with pytest.raises(TypeError, match=rf"{cls.__name__}\.{f.name} must be"):
                dataclasses.replace(base, **{f.name: (bad, *default[1:]) if isinstance(default, tuple) else bad})
            checked += 1
    assert checked >= 80
    from delfly_gym.plant.actuators import AirframeParams

    with pytest.raises(TypeError, match=r"AirframeParams\.inertia_kgm2 must be numbers"):
        AirframeParams(inertia_kgm2=(3e-5, "1e-4", 1e-4))
    assert AirframeParams(inertia_kgm2=np.array([3e-5, 1.3e-4, 1.25e-4])).inertia_kgm2[1] == 1.3e-4
