"""The bridge's loop with the server's ROS 2 face off and on, side by side (docs/ros2.md,
docs/benchmarks.md): a server and a simulated bridge (the release build), run for
`--seconds` each way; with the face on, a subscriber to every ROS 2 topic of the robot on
the same machine (as `ros2 topic echo` would be). Prints one JSON line per run: the loop's
missed deadlines and its wake-up and compute percentiles over the run, from the bridge's own
health reports, and the ROS 2 samples the subscriber got.

    PHRI=target/release/phri .venv/bin/python scripts/ros2_loop.py --seconds 60

A figure, not a pass mark: tests/python/test_docs.py runs it briefly and checks only that
it reports both runs.
"""
import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time

import zenoh


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def run(phri, seconds, ros2):
    with tempfile.TemporaryDirectory() as tmp:
        http, zport = free_port(), free_port()
        robot = "loop%d" % os.getpid()
        with open(os.path.join(tmp, "server.toml"), "w") as f:
            f.write(f'[http]\nlisten = "127.0.0.1:{http}"\n[storage]\ndata_dir = "{tmp}/data"\n'
                    f'[zenoh]\nlisten = ["tcp/127.0.0.1:{zport}"]\n[foxglove]\nlisten = ""\n'
                    f'[ros2]\nenabled = {"true" if ros2 else "false"}\n')
        with open(os.path.join(tmp, "bridge.toml"), "w") as f:
            # The loop as deployed: SCHED_FIFO 80 and mlockall by default, where permitted.
            f.write(f'robot = "{robot}"\nbackend = "sim"\n'
                    f'[zenoh]\nmode = "client"\nconnect = ["tcp/127.0.0.1:{zport}"]\nlisten = []\n')
        env = dict(os.environ, PHRI_TOKEN="ros2-loop-token-0123456789")
        procs = [subprocess.Popen([phri, "server", "--config", f"{tmp}/server.toml"], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
        procs.append(subprocess.Popen([phri, "bridge", "--config", f"{tmp}/bridge.toml"], cwd=tmp,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        session = None
        try:
            conf = zenoh.Config.from_json5(
                '{mode:"client",connect:{endpoints:["tcp/127.0.0.1:%d"]},scouting:{multicast:{enabled:false}}}'
                % zport)
            end = time.monotonic() + 60
            while session is None:
                try:
                    session = zenoh.open(conf)
                except zenoh.ZError:
                    if time.monotonic() > end:
                        raise
                    time.sleep(0.2)
            reports, ros = [], [0]
            subs = [session.declare_subscriber(f"phri/{robot}/health",
                                               lambda s: reports.append(json.loads(s.payload.to_string())))]
            if ros2:
                subs.append(session.declare_subscriber(f"0/{robot}/**", lambda s: ros.__setitem__(0, ros[0] + 1)))
            end = time.monotonic() + 120
            while not reports and time.monotonic() < end:
                time.sleep(0.1)
            if not reports:
                raise SystemExit("no health report from the bridge")
            first = reports[-1]
            ros[0] = 0
            time.sleep(seconds)
            last = reports[-1]
            for s in subs:
                s.undeclare()
            return {
                "ros2": ros2,
                "seconds": round(last["t"] - first["t"], 1),
                "missed_deadlines": last["missed_deadlines"] - first["missed_deadlines"],
                "wakeup_p99_us": last["wakeup"]["p99_us"],
                "wakeup_max_us": last["wakeup"]["max_us"],
                "compute_p99_us": last["compute"]["p99_us"],
                "ros2_samples": ros[0],
            }
        finally:
            if session is not None:
                session.close()
            for p in reversed(procs):
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    a = ap.parse_args()
    phri = os.path.abspath(os.environ.get("PHRI", "target/release/phri"))
    for ros2 in (False, True):
        print(json.dumps(run(phri, a.seconds, ros2)))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
