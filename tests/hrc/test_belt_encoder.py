"""The simulated off-board belt encoder and its wireless link: rate, noise, loss, order, outage."""

import numpy as np
import pytest

from hrc.world.belt_encoder import BeltEncoderConfig, BeltEncoderLink, quantise
from navstack.errors import ConfigError
from navstack.surface import SpeedSchedule

BELT_SPEED = 0.0789  # m/s, factory belt (DESIGN.md section 3)


def _collect(config, duration_s, poll_hz=100.0, seed=0, schedule=None):
    """Poll a link for ``duration_s``: list of (poll time, message), in arrival order."""
    schedule = schedule or SpeedSchedule.constant(BELT_SPEED)
    link = BeltEncoderLink(config, schedule, np.random.default_rng(seed))
    received = []
    for i in range(round(duration_s * poll_hz) + 1):
        t = i / poll_hz
        received += [(t, msg) for msg in link.poll(t)]
    return received, link


def test_rate_is_30_hz():
    received, _ = _collect(BeltEncoderConfig(), 10.0)
    assert abs(len(received) - 300) <= 3          # 30 Hz over 10 s, minus those still in flight
    stamps = np.array(sorted(m.stamp_s for _, m in received))
    assert np.allclose(np.diff(stamps), 1 / 30, atol=1e-12)
    assert stamps[0] == 0.0


def test_noise_sigma_and_mean_measured_from_samples():
    config = BeltEncoderConfig(quantum_m_s=0.0)
    received, _ = _collect(config, 40.0)
    speeds = np.array([m.speed_m_s for _, m in received])
    assert len(speeds) > 1150
    assert np.std(speeds, ddof=1) == pytest.approx(0.0017, rel=0.08)
    assert abs(np.mean(speeds) - BELT_SPEED) < 4 * 0.0017 / np.sqrt(len(speeds))


def test_quantised_without_noise():
    schedule = SpeedSchedule.ramp_on(BELT_SPEED, at_s=0.5, ramp_s=3.0)
    config = BeltEncoderConfig(speed_noise_m_s=0.0, quantum_m_s=0.001)
    received, _ = _collect(config, 4.0, schedule=schedule)
    for _, msg in received:
        assert msg.speed_m_s / 0.001 == pytest.approx(round(msg.speed_m_s / 0.001), abs=1e-9)
        assert abs(msg.speed_m_s - schedule.speed_at(msg.stamp_s)) <= 0.0005 + 1e-12


def test_latency_mean_and_jitter():
    received, _ = _collect(BeltEncoderConfig(), 20.0, poll_hz=1000.0)
    delay = np.array([t - m.stamp_s for t, m in received])  # arrival, to within 1 ms
    assert np.mean(delay) == pytest.approx(0.04 + 0.0005, abs=0.002)
    assert np.std(delay) == pytest.approx(0.015, rel=0.1)


def test_latency_never_negative_with_big_jitter():
    config = BeltEncoderConfig(latency_s=0.005, jitter_s=0.05)
    received, _ = _collect(config, 10.0, poll_hz=1000.0)
    assert all(t >= m.stamp_s for t, m in received)


def test_packet_loss_fraction_measured_from_sequence_gaps():
    received, link = _collect(BeltEncoderConfig(packet_loss=0.2), 60.0)
    seqs = sorted(m.seq for _, m in received)
    sent = seqs[-1] + 1
    assert len(set(seqs)) == len(seqs)
    lost = 1.0 - len(seqs) / sent
    assert lost == pytest.approx(0.2, abs=0.03)     # 1800 samples: sd of the fraction ~0.01
    assert link.sent >= sent


def test_big_jitter_reorders_packets_and_fifo_does_not():
    config = BeltEncoderConfig(jitter_s=0.05)
    received, _ = _collect(config, 20.0)
    stamps = np.array([m.stamp_s for _, m in received])
    overtaken = np.mean(np.diff(stamps) < 0)
    assert overtaken > 0.1
    fifo, _ = _collect(BeltEncoderConfig(jitter_s=0.05, reorder=False), 20.0)
    fifo_stamps = np.array([m.stamp_s for _, m in fifo])
    assert np.all(np.diff(fifo_stamps) > 0)
    assert abs(len(fifo) - len(received)) <= 3


def test_default_link_keeps_order_mostly():
    received, _ = _collect(BeltEncoderConfig(), 20.0)
    stamps = np.array([m.stamp_s for _, m in received])
    assert np.mean(np.diff(stamps) < 0) < 0.1    # jitter 15 ms < period 33 ms: rare swaps


def test_nothing_arrives_during_an_outage():
    config = BeltEncoderConfig(outage_start_s=3.0, outage_s=2.0)
    received, _ = _collect(config, 8.0, poll_hz=200.0)
    arrivals = np.array([t for t, _ in received])
    assert not np.any((arrivals >= 3.0) & (arrivals < 5.0))
    assert np.sum(arrivals < 3.0) > 80 and np.sum(arrivals >= 5.0) > 80
    after = min(m.stamp_s for t, m in received if t >= 5.0)
    assert 4.85 < after < 5.05                      # the first sample sent late enough to arrive


def test_same_seed_same_stream_whatever_the_poll_rate():
    config = BeltEncoderConfig(packet_loss=0.1, jitter_s=0.04)
    schedule = SpeedSchedule.stop_and_restart(BELT_SPEED, 2.0, 4.0)
    a, _ = _collect(config, 6.0, poll_hz=100.0, seed=7, schedule=schedule)
    b, _ = _collect(config, 6.0, poll_hz=200.0, seed=7, schedule=schedule)
    c, _ = _collect(config, 6.0, poll_hz=100.0, seed=8, schedule=schedule)
    messages_a = [m for _, m in a]
    assert messages_a == [m for _, m in b]
    assert messages_a != [m for _, m in c]


def test_samples_use_the_generator_three_scalar_draws_each_in_stamp_order():
    """The link takes its samples a block ahead; they are still those of n_k, loss draw, j_k
    drawn from the generator sample after sample, each delivered once it has arrived."""
    config = BeltEncoderConfig(packet_loss=0.1, jitter_s=0.04)
    schedule = SpeedSchedule.stop_and_restart(BELT_SPEED, 2.0, 4.0)
    received, link = _collect(config, 10.0, seed=7, schedule=schedule)
    rng, expected = np.random.default_rng(7), {}
    for seq in range(link.sent):                     # more than one block of samples
        stamp = seq / config.rate_hz
        noise, loss_draw, jitter = rng.standard_normal(), rng.random(), rng.standard_normal()
        speed = (quantise(schedule.speed_at(stamp), config.quantum_m_s)
                 + config.speed_noise_m_s * noise)
        arrival = stamp + max(0.0, config.latency_s + config.jitter_s * jitter)
        if loss_draw >= config.packet_loss:
            expected[seq] = (stamp, speed, arrival)
    assert link.sent > 2 * BeltEncoderLink.BLOCK
    assert len(received) > 250
    for t, msg in received:
        stamp, speed, arrival = expected[msg.seq]
        assert (msg.stamp_s, msg.speed_m_s) == (stamp, speed)
        assert arrival <= t < arrival + 0.01 + 1e-12          # polled at 100 Hz
    assert {m.seq for _, m in received} == {s for s, (_, _, a) in expected.items() if a <= 10.0}


def test_irregular_polls_and_time_only_forward():
    link = BeltEncoderLink(BeltEncoderConfig(), SpeedSchedule.constant(BELT_SPEED),
                           np.random.default_rng(1))
    got = link.poll(0.5) + link.poll(0.5) + link.poll(0.731) + link.poll(2.0)
    assert abs(len(got) - 2.0 * 30) <= 3
    assert len({m.seq for m in got}) == len(got)
    with pytest.raises(ValueError):
        link.poll(1.9)


@pytest.mark.parametrize("key, value", [("packet_loss", 1.0), ("jitter_s", -0.01),
                                        ("rate_hz", 0.0), ("outage_s", -1.0)])
def test_config_rejects_out_of_range(key, value):
    with pytest.raises(ConfigError, match=key):
        BeltEncoderConfig(**{key: value})
