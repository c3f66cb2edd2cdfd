"""One percentile definition (nearest rank) for the loop's status, the simulator, the soak and the bench."""

from __future__ import annotations

import math

import pytest

from groundstation.bench import anchors, mavlink_latency, suite
from groundstation.core.percentiles import percentile, percentiles
from groundstation.runtime.timing import LatenessStats
from sim_vehicle.stats import LatencyStats


def test_nearest_rank_is_a_measured_sample_never_an_interpolation() -> None:
    samples = [float(v) for v in range(1, 101)]  # 1..100
    assert percentiles(samples, 0, 50, 99, 100) == (1.0, 50.0, 99.0, 100.0)
    assert percentile([10.0, 20.0], 50) == 10.0  # numpy's interpolation would say 15
    assert percentile([10.0, 20.0], 51) == 20.0
    assert percentile([5.0, 1.0, 3.0], 99) == 5.0  # order of the input does not matter
    assert percentile([], 99) == 0.0 and math.isnan(percentile([], 99, empty=math.nan))


@pytest.mark.parametrize("data", [[3.0, 1.0, 2.0], [float(v % 17) for v in range(250)], [7.0]])
def test_every_figure_and_anchor_uses_it(data: list[float]) -> None:
    p50, p99 = percentiles(data, 50, 99)
    stats = LatenessStats(window=len(data))
    for v in data:
        stats.add(v, 0)
    assert stats.percentiles(50, 99) == (p50, p99)
    assert suite._percentiles(data) == {"p50": p50, "p99": p99}
    us = anchors._percentiles_us([v / 1e6 for v in data])
    assert us["p50"] == pytest.approx(p50) and us["p99"] == pytest.approx(p99) and us["n"] == len(data)
    assert mavlink_latency._percentiles(data) == {"p50": p50, "p99": p99, "n": len(data)}
    sim = LatencyStats(window=len(data), remember=len(data))
    for seq, v in enumerate(data):  # a sample published at 0 ns, its command v us later
        sim.published(seq, 0)
        sim.command(seq, round(v * 1000))
    assert (sim.summary()["p50"], sim.summary()["p99"]) == (p50, p99)
