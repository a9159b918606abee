"""Warnings as time spans, whatever the blocks the samples arrive in."""

import numpy as np

from ergocap.heading.report import SpanTracker


def test_spans_merge_across_blocks_and_short_ones_are_dropped():
    t = np.arange(100) / 10.0
    miss = np.zeros((100, 2), bool)
    miss[10:40, 0] = True  # 3 s
    miss[50:52, 0] = True  # 0.2 s: dropped
    miss[80:, 1] = True  # open at the end
    reasons = [[f"r{i}" for i in range(100)], ["x"] * 100]
    one = SpanTracker(("a", "b"), min_s=0.5)
    one.feed(t, miss, reasons)
    many = SpanTracker(("a", "b"), min_s=0.5)
    for a, b in ((0, 7), (7, 25), (25, 26), (26, 51), (51, 100)):
        many.feed(t[a:b], miss[a:b], [r[a:b] for r in reasons])
    assert one.warnings() == many.warnings()
    (wa, wb) = one.warnings()
    assert (wa.sensor, wa.start_s, wa.end_s, wa.reason) == ("a", 1.0, 3.9, "r39")  # reason of the span's last sample
    assert (wb.sensor, wb.start_s, wb.end_s) == ("b", 8.0, 9.9)
