#!/usr/bin/env python3
"""Does the dashboard's stream disturb the robot's loop? Starts `phri server` and a simulated
`phri bridge` (release build), reads the bridge's health reports for a while with no stream
client, then with 50 WebSocket clients at 100 Hz, and prints the loop's wake-up and compute
percentiles of both phases (docs/benchmarks.md).

    cargo build --release
    .venv/bin/python scripts/bench_ws_load.py --seconds 30

Needs the `websockets` package (tests/python/requirements.txt).
"""
import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

import websockets


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def get(url):
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.loads(r.read())


async def collect(base, robot, seconds, clients, hz):
    """Health reports over `seconds`, with `clients` stream clients running meanwhile."""
    received = [0] * clients
    stop = asyncio.Event()

    async def client(i):
        url = base.replace("http", "ws") + f"/robots/{robot}/stream?hz={hz}"
        async with websockets.connect(url, max_size=None) as ws:
            while not stop.is_set():
                try:
                    await asyncio.wait_for(ws.recv(), timeout=1.0)
                    received[i] += 1
                except asyncio.TimeoutError:
                    pass

    tasks = [asyncio.create_task(client(i)) for i in range(clients)]
    reports, last = [], None
    end = time.time() + seconds
    while time.time() < end:
        await asyncio.sleep(0.25)
        h = (await asyncio.to_thread(get, f"{base}/robots/{robot}"))["health"]
        if h and h["seq"] != last:
            last = h["seq"]
            reports.append(h)
    stop.set()
    await asyncio.gather(*tasks, return_exceptions=True)
    return reports, sum(received)


def summary(reports):
    def col(group, key):
        return [r[group][key] for r in reports]
    return {
        "reports": len(reports),
        "wakeup_p50_us_median": sorted(col("wakeup", "p50_us"))[len(reports) // 2],
        "wakeup_p99_us_max": max(col("wakeup", "p99_us")),
        "wakeup_p999_us_max": max(col("wakeup", "p999_us")),
        "wakeup_max_us": max(col("wakeup", "max_us")),
        "compute_p50_us_median": sorted(col("compute", "p50_us"))[len(reports) // 2],
        "compute_p99_us_max": max(col("compute", "p99_us")),
        "missed_deadlines": reports[-1]["missed_deadlines"] - reports[0]["missed_deadlines"],
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30)
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--hz", type=int, default=100)
    ap.add_argument("--phri", default=os.environ.get("PHRI", "target/release/phri"))
    args = ap.parse_args()
    tmp = tempfile.mkdtemp()
    http, zport, robot = free_port(), free_port(), "bench"
    with open(os.path.join(tmp, "server.toml"), "w") as f:
        f.write(f'[http]\nlisten = "127.0.0.1:{http}"\nstream_hz = {args.hz}\n'
                f'[storage]\ndata_dir = "{tmp}/data"\n[zenoh]\nlisten = ["tcp/127.0.0.1:{zport}"]\n')
    with open(os.path.join(tmp, "bridge.toml"), "w") as f:
        f.write(f'robot = "{robot}"\nbackend = "sim"\n'
                f'[zenoh]\nmode = "client"\nconnect = ["tcp/127.0.0.1:{zport}"]\nlisten = []\n')
    env = dict(os.environ, PHRI_TOKEN="bench-token-0123456789")
    procs = [subprocess.Popen([args.phri, "server", "--config", f"{tmp}/server.toml"], env=env,
                              stderr=subprocess.DEVNULL),
             subprocess.Popen([args.phri, "bridge", "--config", f"{tmp}/bridge.toml"],
                              stderr=subprocess.DEVNULL)]
    base = f"http://127.0.0.1:{http}/api"
    try:
        for _ in range(200):
            try:
                if get(f"{base}/robots/{robot}")["health"]:
                    break
            except Exception:
                pass
            time.sleep(0.1)
        out = {}
        for name, clients in (("no stream client", 0), (f"{args.clients} clients at {args.hz} Hz", args.clients)):
            reports, messages = asyncio.run(collect(base, robot, args.seconds, clients, args.hz))
            out[name] = dict(summary(reports), stream_messages=messages)
        print(json.dumps(out, indent=1))
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=20)


if __name__ == "__main__":
    sys.exit(main())
