#!/usr/bin/env python3
"""Jog a robot from afar with eclipse-zenoh: force samples on phri/<robot>/teleop.

    pip install eclipse-zenoh==1.10.2
    python examples/python/teleop.py                            # the keyboard, `phri up`'s router
    python examples/python/teleop.py --pattern line --seconds 1 --force 20
    python examples/python/teleop.py --config zenoh/operator-lwr.json5 --robot lwr   # the secured profile
    python examples/python/teleop.py --latency 50               # measure the latency, idle robot

It connects as the robot's operator: by default with the identity `phri up` writes,
data/zenoh/operator-<robot>.json5 under the directory it was started in (docs/topics.md);
without an identity the router refuses the session.

Idle, the robot's held position moves with the force (20 N: 0.1 m/s); during a cycle the force
acts as a second person's push (docs/teleop.md). The bridge stops obeying 100 ms after the last
sample (the deadman), so this sends at `--rate` Hz all the time the force is wanted, and zero
when it is not. Keyboard: w/s +-x, a/d +-y, r/f +-z, space stops, q quits; each key holds its
force for 0.3 s.
"""
import argparse
import json
import math
import os
import select
import sys
import time

import zenoh


def config(args):
    path = args.config or os.path.join("data", "zenoh", f"operator-{args.robot}.json5")
    if not os.path.exists(path):
        raise SystemExit(f"{path}: no operator identity here; run this from the directory `phri up` "
                         "runs in, or pass --config (docs/topics.md)")
    conf = zenoh.Config.from_file(path)
    conf.insert_json5("mode", json.dumps(args.mode))
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    return conf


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
    ap.add_argument("--connect", help="Zenoh router endpoint, instead of the identity file's")
    ap.add_argument("--mode", default="client", choices=["client", "peer"])
    ap.add_argument("--config", help="the operator's identity (default: data/zenoh/operator-<robot>.json5, "
                    "as phri up writes it; the secured profile's operator-<robot>.json5)")
    ap.add_argument("--pattern", help="line, square or circle instead of the keyboard")
    ap.add_argument("--force", type=float, default=20.0, help="N (the bridge caps it, 40 N by default)")
    ap.add_argument("--seconds", type=float, default=4.0, help="how long a pattern runs")
    ap.add_argument("--rate", type=float, default=200.0, help="samples per second (at most 1000)")
    ap.add_argument("--latency", type=int, metavar="N",
                    help="measure instead: N short 5 N steps, alternately along +x and -x, on an idle robot")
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

        if args.latency:
            latency(session, send, f"phri/{args.robot}/state", args.latency)
            return
        start = time.monotonic()
        if args.pattern:
            while (t := time.monotonic() - start) < args.seconds:
                send(pattern(args.pattern, args.force, t))
                time.sleep(period)
            send([0.0, 0.0, 0.0])
            print(f"sent {seq} samples on {key} in {time.monotonic() - start:.2f} s", flush=True)
            return
        keyboard(send, period, args.force, key)


def latency(session, send, state_key, steps, force=5.0):
    """Times N operator steps end to end, on this machine's clock alone: from the put of one
    sample to the first state the robot publishes with that force applied (`f_op`), which is
    the operator's round trip through the router, the bridge's loop and back. Also reports the
    bridge's own measure of the one-way part (`op_delay_ms`: the sample's arrival at the
    bridge minus its stamp, which needs the two clocks synchronised). Each step is a sample
    sent every 5 ms until it shows, then a zero; the steps alternate along +x and -x so that
    the idle arm ends where it began (each jogs it by a millimetre or so)."""
    import queue
    states = queue.Queue()

    def on_state(sample):
        st = json.loads(sample.payload.to_bytes())
        states.put((time.monotonic_ns(), st.get("mode"), st.get("f_op") or [0.0, 0.0, 0.0], st.get("op_delay_ms")))

    sub = session.declare_subscriber(state_key, on_state)
    round_trips, one_way = [], []
    try:
        first = states.get(timeout=10)
        if first[1] != "idle":
            raise SystemExit(f"--latency needs an idle robot; it is {first[1]}")
        # Zeros first, until the robot shows an operator sample in force (`op_delay_ms`): a
        # publisher's first samples can go before the routes to the bridge are known (across
        # a router that took up to seconds), and would be lost from the first step's timing.
        deadline = time.monotonic() + 10.0
        while True:
            send([0.0, 0.0, 0.0])
            time.sleep(0.005)
            seen = False
            while not states.empty():
                seen |= states.get_nowait()[3] is not None
            if seen:
                break
            if time.monotonic() > deadline:
                raise SystemExit("no state showed an operator sample in force within 10 s: "
                                 "is the teleop key reachable (the operator identity, the router)?")
        for i in range(steps):
            sign = 1.0 if i % 2 == 0 else -1.0
            while not states.empty():
                states.get_nowait()
            t0 = time.monotonic_ns()
            send([sign * force, 0.0, 0.0])
            deadline = time.monotonic() + 2.0
            resend = time.monotonic() + 0.005
            while True:
                # The step's sample again every 5 ms until it shows (the time counts from the
                # first): an operator sends at a steady rate, and one sample may be lost.
                if time.monotonic() >= resend:
                    send([sign * force, 0.0, 0.0])
                    resend = time.monotonic() + 0.005
                try:
                    at, mode, f_op, delay = states.get(timeout=max(0.0, min(deadline, resend) - time.monotonic()))
                except queue.Empty:
                    if time.monotonic() < deadline:
                        continue
                    raise SystemExit(f"step {i + 1}: no state with the force applied within 2 s")
                if mode != "idle":
                    raise SystemExit(f"step {i + 1}: the robot left idle ({mode})")
                if sign * f_op[0] > 0.0:
                    round_trips.append((at - t0) / 1e6)
                    if delay is not None:
                        one_way.append(delay)
                    break
            send([0.0, 0.0, 0.0])
            time.sleep(0.05 + 0.01 * (i % 3))
    finally:
        sub.undeclare()

    def q(v, p):
        v = sorted(v)
        return v[min(len(v) - 1, int(p * len(v)))]

    for name, v in (("round trip, put to the first state with the force applied", round_trips),
                    ("one way, the bridge's op_delay_ms", one_way)):
        print(f"{name}: p50 {q(v, 0.5):.2f} ms, p95 {q(v, 0.95):.2f} ms, max {max(v):.2f} ms ({len(v)} steps)",
              flush=True)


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
