import numpy as np
import pytest

from delfly_gym.plant.sensors import (
    K_NEXT_SEND,
    K_OUTAGE_UNTIL,
    K_RECEIVED,
    K_T,
    N_CAPTURE_FIELDS,
    N_LINK_STATE,
    N_PACKET_FIELDS,
    PENDING_SIZE,
    RING_SIZE,
    LinkParams,
    link_update,
    record_capture,
)


def _run_link(params: LinkParams, duration_s: float, seed: int = 0, tick_s: float = 1 / 480):
    """Drive the link with a still target; returns arrival times and the sample age at each
    30 Hz control instant."""
    stream = np.random.default_rng(seed).bit_generator.random_raw(4).reshape(1, 4)
    p = params.to_array()
    link = np.zeros(N_LINK_STATE)
    link[K_NEXT_SEND] = 0.01
    link[K_OUTAGE_UNTIL] = -1.0
    link[K_T] = -1.0
    ring = np.zeros((RING_SIZE, N_CAPTURE_FIELDS))
    pending = np.full((PENDING_SIZE, N_PACKET_FIELDS), np.inf)
    arrivals, ages = [], []
    next_capture = 0.0
    n = int(duration_s / tick_s)
    control_every = int(round((1 / 30) / tick_s))
    received = 0
    for k in range(n):
        t = k * tick_s
        if t >= next_capture - 1e-12:
            record_capture(ring, link, t, 0.0, 0.0, 0.0)
            next_capture += 1 / 120
        link_update(link, ring, pending, t, p, stream, 0, 1.0, 3)
        if link[K_RECEIVED] > received:
            received = link[K_RECEIVED]
            arrivals.append(t)
        if k % control_every == 0 and t > 1.0:
            ages.append(t - link[K_T])
    return np.array(arrivals), np.array(ages)


@pytest.fixture(scope="module")
def default_link():
    return _run_link(LinkParams(outage_rate_hz=0.0), 600.0)


def test_inter_arrival_statistics_match_the_ojf_logs(default_link):
    arrivals, _ = default_link
    gaps = np.diff(arrivals) * 1e3
    assert np.median(gaps) == pytest.approx(33.5, abs=1.5)
    assert 2.0 <= gaps[gaps < 50].std() <= 7.0
    assert 41.0 <= np.percentile(gaps, 99) <= 73.0
    assert 0.006 <= np.mean(gaps > 50.0) <= 0.022


def test_sample_age_at_the_autopilot(default_link):
    _, ages = default_link
    mean_age_ms = ages.mean() * 1e3
    # camera latency + capture quantisation + network delay (15-40 ms) plus the 0-33 ms hold
    assert 15.0 + 8.0 <= mean_age_ms <= 40.0 + 17.0
    assert ages.min() >= LinkParams().camera_latency_s - 1e-9


def test_outages_silence_the_link():
    arrivals, _ = _run_link(LinkParams(outage_rate_hz=0.2, outage_mean_duration_s=1.5), 300.0, seed=3)
    gaps = np.diff(arrivals)
    assert gaps.max() > 1.0
    assert np.sum(gaps > 0.5) >= 10


def test_ideal_link_delivers_every_packet():
    ideal = LinkParams(
        delay_min_s=0.0, delay_median_extra_s=0.0, loss_probability=0.0, outage_rate_hz=0.0, send_jitter_std_s=0.0
    )
    arrivals, ages = _run_link(ideal, 60.0)
    gaps = np.diff(arrivals)
    assert np.all(np.abs(gaps - 1 / 30) < 1 / 480 + 1e-9)
    assert ages.max() < 1 / 30 + 1 / 120 + LinkParams().camera_latency_s + 1e-6


def test_an_injected_tracking_outage_silences_the_link_for_its_duration_and_no_longer():
    import gymnasium as gym

    from delfly_gym import ENV_ID
    from delfly_gym.envs.layout import O_AGE

    env = gym.make(ENV_ID, wind_speed_mps=1.2, link_outage_rate_hz=0.0, link_loss_probability=0.0)
    obs, _ = env.reset(seed=4)
    hold = env.unwrapped.trim_action()
    for _ in range(60):
        obs, *_ = env.step(hold)
    assert obs[O_AGE] < 0.1
    env.unwrapped.start_tracking_outage(2.0)
    ages = []
    for _ in range(90):  # 3 s
        obs, *_ = env.step(hold)
        ages.append(float(obs[O_AGE]))
    ages = np.array(ages)
    # packets in flight at the start still land; then the sample ages for 2 s, then fresh ones again
    assert 1.95 <= ages.max() <= 2.1 and ages[:55].max() > 1.6
    assert ages[-20:].max() < 0.1
    with pytest.raises(ValueError, match="duration_s"):
        env.unwrapped.start_tracking_outage(float("nan"))
    with pytest.raises(ValueError, match="duration_s"):
        env.unwrapped.start_tracking_outage(True)
    env.reset(seed=4)  # a reset ends it
    obs, *_ = env.step(hold)
    assert obs[O_AGE] < 0.1
    env.close()
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", link_outage_rate_hz=0.0)
    obs, _ = venv.reset(seed=1)
    for _ in range(30):
        obs, *_ = venv.step(venv.unwrapped.trim_actions())
    venv.unwrapped.start_tracking_outage(1.0, indices=[1])
    for _ in range(25):
        obs, *_ = venv.step(venv.unwrapped.trim_actions())
    assert obs[1, O_AGE] > 0.6 and obs[0, O_AGE] < 0.1 and obs[2, O_AGE] < 0.1
    with pytest.raises(ValueError, match="rows"):
        venv.unwrapped.start_tracking_outage(1.0, indices=[3])
    venv.close()
