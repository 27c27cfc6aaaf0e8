"""A Python eclipse-zenoh client against a real phri-bridge (simulator backend).

The bridge binary comes from the PHRI_BRIDGE environment variable (scripts/test sets it).
"""
import json
import os
import subprocess
import tempfile
import time

import zenoh

from helpers import free_port


def start_bridge(tmp, robot, port):
    path = os.path.join(tmp, "bridge.toml")
    with open(path, "w") as f:
        f.write(
            f'robot = "{robot}"\nbackend = "sim"\n[realtime]\npriority = 0\nlock_memory = false\n'
            f'[zenoh]\nmode = "peer"\nconnect = []\nlisten = ["tcp/127.0.0.1:{port}"]\n'
        )
    return subprocess.Popen([os.environ["PHRI_BRIDGE"], "--config", path],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def open_client(port):
    conf = zenoh.Config.from_json5(
        '{mode:"client",connect:{endpoints:["tcp/127.0.0.1:%d"]},scouting:{multicast:{enabled:false}}}' % port)
    deadline = time.time() + 20
    while True:
        try:
            return zenoh.open(conf)
        except Exception:
            if time.time() > deadline:
                raise
            time.sleep(0.1)


def test_state_at_1khz_without_gaps_and_gains_over_zenoh():
    robot = "py%d" % os.getpid()
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        bridge = start_bridge(tmp, robot, port)
        session = None
        try:
            session = open_client(port)
            seqs = []
            first = {}

            def on_state(sample):
                st = json.loads(sample.payload.to_bytes())
                if not first:
                    first.update(st)
                seqs.append(st["seq"])

            # A callback keeps up with 1 kHz; it only appends.
            sub = session.declare_subscriber(f"phri/{robot}/state", on_state)
            t0 = time.time()
            while not seqs and time.time() - t0 < 20:
                time.sleep(0.05)
            assert seqs, "no state received"
            start = len(seqs)
            time.sleep(10.0)
            window = seqs[start:]
            gaps = [b - a for a, b in zip(window, window[1:]) if b - a != 1]
            assert not gaps, f"{len(gaps)} gaps in {len(window)} samples"
            assert len(window) >= 9000, f"{len(window)} samples in 10 s"
            for key in ("seq", "t", "mode", "cycle", "x", "tau", "xi", "k", "beta", "tank",
                        "p", "p_d", "v_d", "v", "f_ext", "err"):
                assert key in first, key
            sub.undeclare()

            # Read the gains, change one, see it applied; a bad value is refused with its name.
            replies = list(session.get(f"phri/{robot}/cmd/gains", timeout=5.0))
            gains = json.loads(replies[0].ok.payload.to_bytes())
            assert gains["stiffness"]["k_max"] == 2000.0
            gains["stiffness"]["k_max"] = 1500.0
            replies = list(session.get(f"phri/{robot}/cmd/gains", payload=json.dumps(gains), timeout=5.0))
            assert json.loads(replies[0].ok.payload.to_bytes())["stiffness"]["k_max"] == 1500.0
            gains["stiffness"]["k_max"] = -3
            replies = list(session.get(f"phri/{robot}/cmd/gains", payload=json.dumps(gains), timeout=5.0))
            assert replies[0].err is not None
            assert "stiffness.k_max" in replies[0].err.payload.to_string()
        finally:
            # An open session left to the interpreter's exit can hang it, failing test or not.
            if session is not None:
                session.close()
            bridge.terminate()
            bridge.wait(timeout=20)
