#!/usr/bin/env python3
"""Jog a robot from afar with eclipse-zenoh: force samples on phri/<robot>/teleop.

    pip install eclipse-zenoh==1.10.2
    python examples/python/teleop.py                            # the keyboard, `phri up`'s router
    python examples/python/teleop.py --pattern line --seconds 1 --force 20
    python examples/python/teleop.py --config zenoh/operator.json5 --robot lwr   # the secured profile

Idle, the robot's held position moves with the force (20 N: 0.1 m/s); during a cycle the force
acts as a second person's push (docs/teleop.md). The bridge stops obeying 100 ms after the last
sample (the deadman), so this sends at `--rate` Hz all the time the force is wanted, and zero
when it is not. Keyboard: w/s +-x, a/d +-y, r/f +-z, space stops, q quits; each key holds its
force for 0.3 s.
"""
import argparse
import json
import math
import select
import sys
import time

import zenoh


def config(args):
    if args.config:
        return zenoh.Config.from_file(args.config)
    return zenoh.Config.from_json5(json.dumps({
        "mode": args.mode,
        "connect": {"endpoints": [args.connect]},
        "scouting": {"multicast": {"enabled": False}},
    }))


def pattern(name, force, t):
    """The force at t seconds of a scripted pattern."""
    if name == "line":
        return [force, 0.0, 0.0]
    if name == "square":  # 1 s per side, in the horizontal plane
        side = int(t) % 4
        return [[force, 0.0, 0.0], [0.0, force, 0.0], [-force, 0.0, 0.0], [0.0, -force, 0.0]][side]
    if name == "circle":  # one turn in 4 s
        a = 2 * math.pi * t / 4.0
        return [force * math.cos(a), force * math.sin(a), 0.0]
    raise SystemExit(f"--pattern {name}: expected line, square or circle")


KEYS = {"w": (0, 1), "s": (0, -1), "a": (1, 1), "d": (1, -1), "r": (2, 1), "f": (2, -1)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="lwr")
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="Zenoh router endpoint")
    ap.add_argument("--mode", default="client", choices=["client", "peer"])
    ap.add_argument("--config", help="a Zenoh config file (the secured profile's operator.json5)")
    ap.add_argument("--pattern", help="line, square or circle instead of the keyboard")
    ap.add_argument("--force", type=float, default=20.0, help="N (the bridge caps it, 40 N by default)")
    ap.add_argument("--seconds", type=float, default=4.0, help="how long a pattern runs")
    ap.add_argument("--rate", type=float, default=200.0, help="samples per second (at most 1000)")
    args = ap.parse_args()
    period = 1.0 / min(max(args.rate, 20.0), 1000.0)
    key = f"phri/{args.robot}/teleop"
    with zenoh.open(config(args)) as session:
        pub = session.declare_publisher(key)
        seq = 0

        def send(force):
            nonlocal seq
            seq += 1
            pub.put(json.dumps({"seq": seq, "stamp_ns": time.time_ns(), "force": force}))

        start = time.monotonic()
        if args.pattern:
            while (t := time.monotonic() - start) < args.seconds:
                send(pattern(args.pattern, args.force, t))
                time.sleep(period)
            send([0.0, 0.0, 0.0])
            print(f"sent {seq} samples on {key} in {time.monotonic() - start:.2f} s", flush=True)
            return
        keyboard(send, period, args.force, key)


def keyboard(send, period, force, key):
    import termios
    import tty
    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    tty.setcbreak(fd)
    print(f"on {key}: w/s a/d r/f jog, space stops, q quits", flush=True)
    held, until = [0.0, 0.0, 0.0], 0.0
    try:
        while True:
            if select.select([sys.stdin], [], [], period)[0]:
                c = sys.stdin.read(1).lower()
                if c == "q":
                    break
                if c in KEYS:
                    axis, sign = KEYS[c]
                    held = [0.0, 0.0, 0.0]
                    held[axis] = sign * force
                    until = time.monotonic() + 0.3
                elif c == " ":
                    held, until = [0.0, 0.0, 0.0], 0.0
            send(held if time.monotonic() < until else [0.0, 0.0, 0.0])
    finally:
        send([0.0, 0.0, 0.0])
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


if __name__ == "__main__":
    main()
