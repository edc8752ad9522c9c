"""Seeded fault injection for one direction of the link, as an ``offboard.link`` tx/rx filter.

A :class:`FaultInjector` is a callable ``(bytes, traffic) -> list[(delay_s, bytes)]``: each datagram (or stream
chunk) becomes zero or more copies, each with its own delay. In this order:

1. outage windows (simulated seconds, from the ``now_s`` callable): the datagram is dropped;
2. drop with ``drop_probability``;
3. corruption with ``corrupt_probability``: ``corrupt_bytes`` random bytes are XOR-ed with a non-zero value
   (so the receiver sees a bad CRC or garbage, never the same frame);
4. delay: ``delay_s`` plus uniform jitter in ``[0, jitter_s]``;
5. reordering with ``reorder_probability``: ``reorder_delay_s`` more, so later datagrams overtake it;
6. duplication with ``duplicate_probability``: a second copy with its own jitter.

Randomness comes from one ``numpy.random.Generator`` per traffic class: ``OTHER`` (heartbeats, commands, most
telemetry) seeded with ``(seed, direction)``, ``LOOP`` (the control loop: state samples down, the setpoints that
answer them up) with ``(seed, direction, 1)``. A given sequence of datagrams of a class always meets the same
faults, whatever else went by: a client's wall-clock heartbeats do not change which setpoints are lost. Delays are
in virtual seconds: the emulator (:mod:`sim_bridge.emulator`) queues a delayed datagram on its own clock until
virtual time reaches its arrival, so a seeded run is reproducible, in lockstep as in real time.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np

from sim_bridge.config import DirectionFaults

UPLINK, DOWNLINK = 0, 1
OTHER, LOOP = 0, 1  # traffic classes, each with its own random sequence


class FaultInjector:
    """Faults for one direction. ``counters`` counts what was done (dropped, corrupted, ...)."""

    def __init__(self, faults: DirectionFaults, seed: int, direction: int,
                 now_s: Callable[[], float] = lambda: 0.0) -> None:
        self.faults = faults
        self.now_s = now_s
        self.rng = np.random.default_rng([seed, direction])  # OTHER
        self._rngs = (self.rng, np.random.default_rng([seed, direction, LOOP]))
        self.counters: Counter[str] = Counter()

    def __call__(self, data: bytes, traffic: int = OTHER) -> list[tuple[float, bytes]]:
        """The copies of ``data`` that get through, each with its delay (s); ``traffic``: OTHER or LOOP."""
        f = self.faults
        rng = self._rngs[traffic]
        self.counters["in"] += 1
        now = self.now_s()
        if any(a <= now < b for a, b in f.outages_s):
            self.counters["outage_dropped"] += 1
            return []
        if f.drop_probability and rng.random() < f.drop_probability:
            self.counters["dropped"] += 1
            return []
        if f.corrupt_probability and data and rng.random() < f.corrupt_probability:
            buf = bytearray(data)
            for i in rng.integers(0, len(buf), size=f.corrupt_bytes):
                buf[int(i)] ^= int(rng.integers(1, 256))
            data = bytes(buf)
            self.counters["corrupted"] += 1
        delay = f.delay_s + (rng.random() * f.jitter_s if f.jitter_s else 0.0)
        if f.reorder_probability and rng.random() < f.reorder_probability:
            delay += f.reorder_delay_s
            self.counters["reordered"] += 1
        out = [(delay, data)]
        if f.duplicate_probability and rng.random() < f.duplicate_probability:
            out.append((f.delay_s + (rng.random() * f.jitter_s if f.jitter_s else 0.0), data))
            self.counters["duplicated"] += 1
        if delay > 0.0:
            self.counters["delayed"] += 1
        return out
