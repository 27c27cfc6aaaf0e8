#!/usr/bin/env python3
"""Subscribe to every robot's state with eclipse-zenoh and print k, tau and the tank energy.

    pip install eclipse-zenoh==1.10.2
    python examples/python/subscribe.py                      # the router of `phri up`
    python examples/python/subscribe.py --connect tcp/robot-pc:7447 --count 50

The state arrives at 1 kHz (docs/topics.md); this prints every 100th sample.
"""
import argparse
import json
import queue

import zenoh


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="Zenoh router endpoint")
    ap.add_argument("--count", type=int, default=0, help="stop after this many lines (0: never)")
    ap.add_argument("--every", type=int, default=100, help="print one sample in this many")
    args = ap.parse_args()
    conf = zenoh.Config.from_json5(json.dumps({
        "mode": "client",
        "connect": {"endpoints": [args.connect]},
        "scouting": {"multicast": {"enabled": False}},
    }))
    samples = queue.Queue(maxsize=10000)
    with zenoh.open(conf) as session:
        # The callback only queues: zenoh calls it on its own threads.
        session.declare_subscriber("phri/*/state", lambda s: samples.put_nowait(s) if not samples.full() else None)
        printed = 0
        print(f"{'robot':>8} {'seq':>9} {'mode':>16} {'k N/m':>9} {'tau s':>8} {'tank J':>8}", flush=True)
        while args.count == 0 or printed < args.count:
            sample = samples.get()
            st = json.loads(sample.payload.to_bytes())
            if st["seq"] % args.every:
                continue
            robot = str(sample.key_expr).split("/")[1]
            print(f"{robot:>8} {st['seq']:>9} {st['mode']:>16} {st['k']:>9.1f} {st['tau']:>8.3f} {st['tank']:>8.4f}", flush=True)
            printed += 1


if __name__ == "__main__":
    main()
