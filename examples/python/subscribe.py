#!/usr/bin/env python3
"""Subscribe to every robot's state with eclipse-zenoh and print k, tau and the tank energy.

    pip install eclipse-zenoh==1.10.2
    python examples/python/subscribe.py                      # the router of `phri up`
    python examples/python/subscribe.py --config zenoh/viewer.json5 --count 50   # the secured profile

It connects as a viewer: by default with the identity `phri up` writes, data/zenoh/viewer.json5
under the directory it was started in (docs/topics.md); without an identity the router refuses
the session.

The state arrives at 1 kHz (docs/topics.md); this prints every 100th sample.
"""
import argparse
import json
import os
import queue

import zenoh


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=os.path.join("data", "zenoh", "viewer.json5"),
                    help="the viewer's identity (default: phri up's, data/zenoh/viewer.json5)")
    ap.add_argument("--connect", help="Zenoh router endpoint, instead of the identity file's")
    ap.add_argument("--count", type=int, default=0, help="stop after this many lines (0: never)")
    ap.add_argument("--every", type=int, default=100, help="print one sample in this many")
    args = ap.parse_args()
    if not os.path.exists(args.config):
        raise SystemExit(f"{args.config}: no viewer identity here; run this from the directory `phri up` "
                         "runs in, or pass --config (docs/topics.md)")
    conf = zenoh.Config.from_file(args.config)
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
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
