"""``/metrics``: frame latency histogram and the service's counters as Prometheus text."""

from __future__ import annotations

import bisect
from typing import Any

__all__ = ["LatencyHistogram", "metrics_text"]


class LatencyHistogram:
    """A Prometheus histogram of frame latencies (seconds), plus exact recent quantiles.

    Parameters
    ----------
    buckets : sequence of float
        Upper bounds (s).
    keep : int
        Recent samples kept for :meth:`quantile` (the benchmark's p50/p99).
    """

    def __init__(self, buckets=(0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.5, 1.0),
                 keep: int = 100_000) -> None:
        self.buckets = tuple(buckets)
        self.counts = [0] * (len(self.buckets) + 1)
        self.sum = 0.0
        self.n = 0
        self.keep = keep
        self.recent: list[float] = []

    def observe(self, x: float) -> None:
        """Add one latency."""
        self.counts[bisect.bisect_left(self.buckets, x)] += 1
        self.sum += x
        self.n += 1
        if len(self.recent) >= self.keep:
            del self.recent[: self.keep // 2]
        self.recent.append(x)

    def quantile(self, p: float) -> float:
        """Quantile ``p`` in [0, 1] of the recent samples (NaN when empty)."""
        if not self.recent:
            return float("nan")
        s = sorted(self.recent)
        return s[min(len(s) - 1, int(round(p * (len(s) - 1))))]

    def prometheus(self, name: str, help_: str) -> list[str]:
        """Text exposition lines."""
        out = [f"# HELP {name} {help_}", f"# TYPE {name} histogram"]
        acc = 0
        for b, c in zip(self.buckets, self.counts):
            acc += c
            out.append(f'{name}_bucket{{le="{b:g}"}} {acc}')
        out.append(f'{name}_bucket{{le="+Inf"}} {self.n}')
        out.append(f"{name}_sum {self.sum:.9f}")
        out.append(f"{name}_count {self.n}")
        return out


def metrics_text(svc: Any) -> str:
    """Prometheus text exposition of a :class:`~ergocap.service.live_service.LiveService`."""
    st = svc.pipeline.stats
    ss = getattr(svc.source, "stats", None)
    lines: list[str] = []

    def counter(name: str, help_: str, value: float | dict[str, float], label: str = "reason") -> None:
        lines.append(f"# HELP {name} {help_}")
        lines.append(f"# TYPE {name} counter")
        if isinstance(value, dict):
            for k, v in value.items():
                lines.append(f'{name}{{{label}="{k}"}} {v}')
        else:
            lines.append(f"{name} {value}")

    src_drop = {"oversize": 0, "malformed": 0, "unknown_sensor": 0}
    if ss is not None:
        src_drop = {"oversize": ss.dropped_oversize, "malformed": ss.dropped_malformed,
                    "unknown_sensor": ss.dropped_unknown_sensor}
    counter("ergocap_frames_total", "Frames processed (kinematics, exposure, scores).", st.frames)
    counter("ergocap_frames_dropped_total",
            "Frames received but not processed: duplicates, too late, malformed (pipeline and source).",
            st.frames_dropped + src_drop["oversize"] + src_drop["malformed"])
    counter("ergocap_packets_dropped_total", "Packets or sensor samples dropped, by reason.", {
        "duplicate": st.dropped_duplicate, "late": st.dropped_late, "malformed": st.dropped_malformed,
        "unknown_sensor": st.dropped_unknown_sensor, "source_oversize": src_drop["oversize"],
        "source_malformed": src_drop["malformed"], "source_unknown_sensor": src_drop["unknown_sensor"]})
    counter("ergocap_packets_total", "Packets handed to the pipeline.", st.packets)
    counter("ergocap_counter_events_total",
            "Worker counter events: sender restarts (new epochs), wrap-arounds, implausible counters dropped.",
            {"restart": st.counter_resets, "wrap": st.counter_wraps, "rejected": st.counter_rejected}, label="event")
    counter("ergocap_workers_refused_total", "Packets of workers refused, by reason (pipeline and source).", {
        "not_allowed": st.dropped_unknown_worker + (ss.extra.get("dropped_unknown_worker", 0) if ss else 0),
        "limit": st.dropped_worker_limit + (ss.extra.get("dropped_worker_limit", 0) if ss else 0),
        "unconfirmed": ss.extra.get("dropped_unconfirmed_worker", 0) if ss else 0})
    counter("ergocap_source_rate_limited_total",
            "Datagrams dropped unread from senders whose messages kept failing to decode.",
            ss.extra.get("dropped_rate_limited", 0) if ss else 0)
    # Counters only some sources have (a socket's): each read by a method of the source.
    for method, name, help_ in (
            ("kernel_drops", "ergocap_source_kernel_drops_total",
             "Datagrams the kernel dropped for the source's socket: receive buffer full, or refused by its "
             "socket filter (not MXTP02)."),
            ("host_buffer_overflows", "ergocap_host_udp_rcvbuf_errors_total",
             "UDP datagrams the host dropped for a full receive buffer, all sockets of the machine together "
             "(/proc/net/snmp RcvbufErrors): overflows only, not what a socket filter refused.")):
        read = getattr(svc.source, method, None)
        value = read() if callable(read) else None
        if value is not None:
            counter(name, help_, value)
    rb = getattr(svc.source, "rcvbuf_bytes", None)
    if isinstance(rb, int):
        lines += ["# HELP ergocap_source_receive_buffer_bytes Receive buffer the kernel granted the source's socket.",
                  "# TYPE ergocap_source_receive_buffer_bytes gauge", f"ergocap_source_receive_buffer_bytes {rb}"]
    if ss is not None:
        counter("ergocap_source_dropped_total", "Messages the source dropped after reading them, by reason: "
                "the consumer's backlog full, samples whose other datagrams never came.",
                {"backlog": ss.extra.get("dropped_backlog", 0), "incomplete_sample": ss.extra.get("incomplete_samples", 0)})
    counter("ergocap_source_received_total", "Messages the source received.", ss.received if ss is not None else 0)
    counter("ergocap_frames_lost_total", "Frames never received (counter gaps), as of now.", st.frames_lost)
    counter("ergocap_frames_late_total", "Frames received out of order and still processed.", st.frames_late)
    counter("ergocap_quaternions_invalid_total", "Sensor samples flagged as gaps, by reason.",
            {"nan": st.quat_nan, "non_unit": st.quat_nonunit})
    counter("ergocap_alerts_total", "Warnings raised and cleared.", dict(svc.alerts.counts), label="state")
    if svc.ft_source is not None:
        fs = svc.ft_source.stats
        counter("ergocap_ft_samples_total", "F/T samples received.", fs.received)
        counter("ergocap_ft_dropped_total", "F/T datagrams dropped, by reason.",
                {"oversize": fs.dropped_oversize, "malformed": fs.dropped_malformed, "unassigned": svc.ft_unassigned})
    rec = svc.recorder
    if rec is not None:
        counter("ergocap_recorder_records_total", "Records the recorder handed to the kernel.", rec.records)
        lines += ["# HELP ergocap_recorder_write_failing 1 while the recorder's last write failed (records kept "
                  "queued and retried).", "# TYPE ergocap_recorder_write_failing gauge",
                  f"ergocap_recorder_write_failing {int(rec.error is not None)}"]
        if rec.archive is not None:
            counter("ergocap_recorder_archived_parts_total", "Journal parts converted to the Parquet archive.",
                    rec.archived_parts)
            lines += ["# HELP ergocap_recorder_parts_not_archived Closed parts whose conversion failed and has not "
                      "succeeded since (kept as .ecr journal parts, read as such).",
                      "# TYPE ergocap_recorder_parts_not_archived gauge",
                      f"ergocap_recorder_parts_not_archived {len(rec.archive_failures)}"]
    lines += ["# HELP ergocap_workers Workers seen.", "# TYPE ergocap_workers gauge",
              f"ergocap_workers {len(svc.pipeline.workers)}"]
    lines += svc.latency.prometheus("ergocap_frame_latency_seconds", "Packet arrival to scores computed.")
    return "\n".join(lines) + "\n"
