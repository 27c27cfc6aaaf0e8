"""The server machine's view in tests/python/test_across_hosts.py, run inside the server's
network namespace (`ip netns exec`): REST to the server there, Zenoh as the viewer through
the standalone router in the router's namespace.

It speaks one JSON object per line on stdout, and takes one word per line on stdin:

- `ready` after the robot is alive, a model is trained and state flows;
- `steady`: it takes the next COUNT states as they come, however long the host takes, and
  prints `steady`: their order, the periods missing between them, the rate and the latency
  (figures for docs/deployment.md, never pass marks);
- `start` starts a cycle and prints `started`;
- `cut` marks the link cut (sent by the test as it cuts it), `restored` its return: the probe
  then waits for `state` to flow again and for the cycle's run, and prints `outage`.
"""
import json
import os
import sys
import threading
import time
import traceback
import urllib.error
import urllib.request

import zenoh

from helpers import wait  # this script's directory is tests/python

http, token, profile, robot, count = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])
base = f"http://127.0.0.1:{http}/api"


def say(**kw):
    print(json.dumps(kw), flush=True)


def rest(method, path, body=None, content_type="application/json"):
    data = None if body is None else (body.encode() if isinstance(body, str) else json.dumps(body).encode())
    req = urllib.request.Request(base + path, data=data, method=method, headers={
        "Authorization": f"Bearer {token}", "Content-Type": content_type})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read() or b"null")


received = []  # (seq, stamp_ns, arrival_ns)
lock = threading.Lock()


def on_state(s):
    now = time.time_ns()
    v = json.loads(s.payload.to_bytes())
    with lock:
        received.append((v["seq"], v["stamp_ns"], now))


def window(after):
    with lock:
        return [r for r in received if r[2] >= after]


def percentile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else None


def main():
    global cut_ns, restored_ns, runs_before, missed_before
    session = zenoh.open(zenoh.Config.from_file(profile))
    session.declare_subscriber(f"phri/{robot}/state", on_state)
    state = wait("the robot's state", lambda: (lambda r: r.get("alive") and r.get("state"))(rest("GET", f"/robots/{robot}")), 90)
    p = state["p"]
    lines = ["t,x,y,z"]
    for i in range(4001):
        s = i / 4000
        h = 10 * s**3 - 15 * s**4 + 6 * s**5
        lines.append(f"{i / 1000.0},{p[0]},{p[1] + 0.12 * h},{p[2] - 0.05 * h}")
    demo = rest("POST", "/demonstrations", "\n".join(lines) + "\n", "text/csv")
    model = rest("POST", "/models", {"demonstration_id": demo["id"]})
    wait("state through the standalone router", lambda: len(received) > 100, 60)
    # The robot's queryables are reachable through the router (not only its liveliness).
    wait("the robot's query route", lambda: rest("GET", f"/robots/{robot}/gains"), 60)
    say(event="ready")

    for line in sys.stdin:
        word = line.strip()
        if word == "steady":
            with lock:
                first = len(received)
            wait(f"{count} states", lambda: len(received) >= first + count, 300)
            with lock:
                w = received[first:first + count]
            seqs = [r[0] for r in w]
            lat = [(r[2] - r[1]) / 1e6 for r in w]
            span_s = (w[-1][2] - w[0][2]) / 1e9 if len(w) > 1 else 0
            say(event="steady", samples=len(w), in_order=all(b > a for a, b in zip(seqs, seqs[1:])),
                rate_hz=(len(w) - 1) / span_s if span_s else 0,
                missing=(seqs[-1] - seqs[0] + 1 - len(seqs)) if seqs else None,
                latency_ms={"p50": percentile(lat, 0.5), "p99": percentile(lat, 0.99), "max": max(lat)})
        elif word == "start":
            runs_before = len(rest("GET", "/runs"))
            start_cycle(model["id"])
            wait("the cycle running", lambda: (rest("GET", f"/robots/{robot}").get("state") or {}).get("mode") == "running", 30)
            with lock:
                seq_before = received[-1][0]
            missed_before = (rest("GET", f"/robots/{robot}").get("health") or {}).get("missed_deadlines", 0)
            say(event="started", seq=seq_before)
        elif word == "cut":
            cut_ns = time.time_ns()
        elif word == "restored":
            restored_ns = time.time_ns()
            with lock:
                before = [r for r in received if r[2] < cut_ns]
            last_before = before[-1][0]
            resumed = wait("state after the link's return", lambda: (lambda w: w[0] if w else None)(window(restored_ns)), 60)
            run = wait("the cycle's run", lambda: (lambda r: r[-1] if len(r) > runs_before else None)(rest("GET", "/runs")), 120)
            runs = rest("GET", "/runs")
            health = rest("GET", f"/robots/{robot}").get("health") or {}
            time.sleep(2.0)  # what the link still held arrives (part of the measurement)
            with lock:
                during = [r for r in received if cut_ns <= r[2] < restored_ns]
                # The periods the bridge measured while the link was down, as they arrived later.
                late = [r for r in received if cut_ns <= r[1] < restored_ns]
            late_seqs = sorted(r[0] for r in late)
            say(event="outage", last_seq_before=last_before, first_seq_after=resumed[0],
                resumed_after_s=(resumed[2] - restored_ns) / 1e9, samples_during=len(during),
                outage_periods_delivered=len(late),
                outage_periods_lost=(late_seqs[-1] - late_seqs[0] + 1 - len(late_seqs)) if late_seqs else None,
                outage_latency_max_s=max(((r[2] - r[1]) / 1e9 for r in late), default=None),
                run=run, runs=len(runs) - runs_before,
                missed_deadlines=health.get("missed_deadlines", 0) - missed_before)
        elif word == "quit":
            break
    session.close()


def start_cycle(model_id):
    """Starts a cycle. A 504 leaves the outcome unknown: a query route through the router can
    lag the robot's liveliness for a moment (nothing was applied), and over TLS a link is
    sometimes re-opened within milliseconds, losing the answer of a command the robot applied
    (tests/python/test_hostile.py, Campaign.read). So after a 504 it looks before asking again,
    once the state had time to show a start: moving to the start or running is started, idle
    is asked again, as test_hostile.py's start_cycle does. (ci43 looked at once, saw idle,
    asked again, was refused with a 409, and failed.)"""
    for attempt in range(10):
        try:
            return rest("POST", f"/robots/{robot}/cycles", {"model_id": model_id})
        except urllib.error.HTTPError as e:
            body = e.read().decode(errors="replace")
            # The server asks again a query that ended with no reply (a stale route, or, over
            # TLS, a link re-opened under the reply): if the first one had reached the bridge,
            # the second is refused as busy, which says the same as a start (ci on 38f10ae).
            # Nobody else starts a cycle here.
            if e.code == 409 and ("not while running" in body or "not while moving" in body):
                return None
            if e.code != 504 or attempt == 9:
                raise RuntimeError(f"POST cycles: {e.code} {body}") from e
            time.sleep(0.5)
            mode = (rest("GET", f"/robots/{robot}").get("state") or {}).get("mode")
            if mode in ("moving_to_start", "running"):
                return None
            if mode != "idle":
                raise RuntimeError(f"POST cycles: 504, then the robot is {mode}") from e


try:
    main()
except BaseException:
    # Say why on stdout (the test reads it) and exit at once: a Zenoh session left open
    # would keep the interpreter from exiting.
    say(event="error", error=traceback.format_exc())
    sys.stdout.flush()
    os._exit(1)
os._exit(0)
