#!/usr/bin/env python3
"""Time one core spent in interrupt handlers, from a perf trace.

Record the control core while `pointwise bench latency` runs its stall probe
(see the book's dated results, docs/src/results/latency.md), then summarise:

    perf record -k mono -C 1 -o irq.data \
        -e irq:irq_handler_entry,irq:irq_handler_exit \
        -e irq:softirq_entry,irq:softirq_exit \
        -e irq_vectors:local_timer_entry,irq_vectors:local_timer_exit \
        -e irq_vectors:reschedule_entry,irq_vectors:reschedule_exit \
        -- sleep 5
    perf script -i irq.data -F time,event,trace | python3 docs/irq_time.py

It prints, per handler, how many ran, their total, median and longest time,
and the share of the traced window they took.
"""

import re
import sys
from collections import defaultdict

LINE = re.compile(r"\s*([\d.]+):\s+(\S+):\s*(.*)")


def durations(lines):
    """Handler name -> list of durations (s), pairing entry and exit events."""
    opened = {}
    out = defaultdict(list)
    first = last = None
    for line in lines:
        m = LINE.match(line)
        if not m:
            continue
        t, event, args = float(m.group(1)), m.group(2), m.group(3)
        first = t if first is None else first
        last = t
        category, name = event.split(":", 1)
        if category == "irq_vectors":
            vector = name.rsplit("_", 1)[0]
            if name.endswith("_entry"):
                opened["vector " + vector] = t
            elif "vector " + vector in opened:
                out["vector " + vector].append(t - opened.pop("vector " + vector))
        elif name == "irq_handler_entry":
            handler = re.search(r"name=(\S+)", args)
            opened["irq"] = (t, "irq " + (handler.group(1) if handler else "?"))
        elif name == "irq_handler_exit" and "irq" in opened:
            start, key = opened.pop("irq")
            out[key].append(t - start)
        elif name in ("softirq_entry", "softirq_exit"):
            action = re.search(r"action=(\w+)", args)
            key = "softirq " + (action.group(1) if action else "?")
            if name == "softirq_entry":
                opened[key] = t
            elif key in opened:
                out[key].append(t - opened.pop(key))
    return out, (last - first if first is not None else 0.0)


def main():
    per_handler, window_s = durations(sys.stdin)
    if window_s <= 0:
        sys.exit("irq_time.py: no events on standard input (pipe `perf script` output in)")
    print(f"window {window_s:.3f} s")
    total = 0.0
    for key, d in sorted(per_handler.items(), key=lambda kv: -sum(kv[1])):
        d.sort()
        total += sum(d)
        print(
            f"{key:<28} n={len(d):>6}  total {sum(d) * 1e3:8.2f} ms  "
            f"median {d[len(d) // 2] * 1e6:6.1f} us  max {d[-1] * 1e6:8.1f} us"
        )
    print(f"all handlers {total * 1e3:.2f} ms = {100 * total / window_s:.2f} % of the window")


if __name__ == "__main__":
    main()
