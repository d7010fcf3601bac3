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
