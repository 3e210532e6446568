"""The off-board belt encoder and its wireless link to the robot.

In the factory a wheel encoder rides on the belt and its speed is sent to the robot over a
wireless link at 30 Hz (Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines",
IEEE RAM 2018, "Sensing the Assembly Line"; belt 78.9 mm/s, sigma 1.7 mm/s). Sample k is taken
on the sender's clock (= the simulated clock) at ``t_k = k / rate_hz`` and measures::

    z_k = q * round(s(t_k) / q) + n_k,        n_k ~ N(0, speed_noise^2)

with s(t) the true belt speed of the :class:`SpeedSchedule` and q the encoder resolution
(q = 0: no quantisation). The link then delays, drops or reorders it::

    lost_k    ~ Bernoulli(packet_loss)
    arrival_k = t_k + max(0, latency + j_k),  j_k ~ N(0, jitter^2)
    arrival_k = max(arrival_k, arrival_(k-1))  if reorder is off (a FIFO link)

and a packet whose arrival falls in the outage window ``[outage_start, outage_start + outage)``
is lost. Sequence numbers count every sample sent, so gaps show the losses. Every random number
comes from the generator passed in, three per sample in stamp order (n_k, the loss draw, j_k),
so the stream is the same for a seed whatever the polling rate. The link takes its samples a
block ahead, in one loop (their stamps are fixed, and the generator serves the link alone);
each message then waits on the link until its arrival time, which is never before its stamp.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from navstack.config import StrictConfig, param
from navstack.sensing.messages import BeltSpeedMessage
from navstack.surface import SpeedSchedule


@dataclass(frozen=True)
class BeltEncoderConfig(StrictConfig):
    rate_hz: float = param(30.0, gt=0.0, le=10000.0, unit="Hz",
                           doc="encoder sample and send rate")
    speed_noise_m_s: float = param(0.0017, ge=0.0, le=0.1, unit="m/s",  # > the 0.08 m/s belt
                                   doc="1-sigma Gaussian noise of a speed sample")
    quantum_m_s: float = param(0.0002, ge=0.0, le=0.02, unit="m/s",  # a quarter of the belt speed
                               doc="encoder speed resolution (0: not quantised)")
    latency_s: float = param(0.04, ge=0.0, le=10.0, unit="s", doc="mean link latency")
    jitter_s: float = param(0.015, ge=0.0, le=10.0, unit="s",
                            doc="1-sigma Gaussian latency jitter (latency never negative)")
    packet_loss: float = param(0.0, ge=0.0, lt=1.0, doc="fraction of packets lost")
    reorder: bool = param(True, doc="jitter may deliver packets out of order (false: FIFO)")
    # a day of simulated time: beyond every run's horizon
    outage_start_s: float = param(0.0, ge=0.0, le=86400.0, unit="s", doc="start of a link outage")
    outage_s: float = param(0.0, ge=0.0, le=86400.0, unit="s",
                            doc="length of the outage (0: none); nothing arrives during it")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def in_outage(self, t_s: float) -> bool:
        """Whether the link is down at ``t_s``: ``outage_start <= t < outage_start + outage``."""
        return self.outage_start_s <= t_s < self.outage_start_s + self.outage_s


def quantise(value: float, quantum: float) -> float:
    """``value`` rounded to a multiple of ``quantum`` (unchanged if quantum = 0)."""
    return quantum * round(value / quantum) if quantum > 0.0 else value


class BeltEncoderLink:
    """Samples the true belt speed and delivers the messages as the robot would receive them."""

    BLOCK = 64          # samples put on the link at once (about 2 s at 30 Hz)

    def __init__(self, config: BeltEncoderConfig, schedule: SpeedSchedule,
                 rng: np.random.Generator) -> None:
        self.config = config
        self.schedule = schedule
        self._rng = rng
        self._next_seq = 0                  # samples taken by the last poll's time
        self._next_stamp_s = self.stamp_of(0)
        self._queued = 0                    # samples already put on the link (a block ahead)
        self._last_arrival_s = -math.inf
        self._last_poll_s = -math.inf
        self._in_flight: list[tuple[float, int, BeltSpeedMessage]] = []  # heap by arrival

    @property
    def sent(self) -> int:
        """Samples taken (and sent, lost or not) so far."""
        return self._next_seq

    def stamp_of(self, seq: int) -> float:
        """Sender time of sample ``seq``: ``seq / rate_hz`` (no accumulated rounding)."""
        return seq / self.config.rate_hz

    def _send_block(self) -> None:
        """Take the next ``BLOCK`` samples and put them on the link (or lose them)."""
        c, rng = self.config, self._rng
        for seq in range(self._queued, self._queued + self.BLOCK):
            stamp = self.stamp_of(seq)
            noise, loss_draw, jitter = rng.standard_normal(), rng.random(), rng.standard_normal()
            speed = (quantise(self.schedule.speed_at(stamp), c.quantum_m_s)
                     + c.speed_noise_m_s * noise)
            arrival = stamp + max(0.0, c.latency_s + c.jitter_s * jitter)
            if not c.reorder:
                arrival = max(arrival, self._last_arrival_s)
            if loss_draw < c.packet_loss or c.in_outage(arrival):
                continue
            self._last_arrival_s = arrival
            heapq.heappush(self._in_flight, (arrival, seq, BeltSpeedMessage(stamp, speed, seq)))
        self._queued += self.BLOCK

    def poll(self, t_s: float) -> list[BeltSpeedMessage]:
        """Messages arriving in (previous poll, t_s], in arrival order (not always stamp order)."""
        if t_s < self._last_poll_s:
            raise ValueError(f"poll: time went backwards ({t_s:g} s < {self._last_poll_s:g} s)")
        self._last_poll_s = t_s
        while self._next_stamp_s <= t_s:
            self._next_seq += 1
            self._next_stamp_s = self.stamp_of(self._next_seq)
        while self._queued < self._next_seq:
            self._send_block()
        in_flight = self._in_flight
        arrived = []
        while in_flight and in_flight[0][0] <= t_s:
            arrived.append(heapq.heappop(in_flight)[2])
        return arrived
