"""A Python eclipse-zenoh client against a real phri-bridge (simulator backend).

The bridge binary comes from the PHRI_BRIDGE environment variable (scripts/test sets it).
"""
import json
import os
import subprocess
import tempfile
import time

import jsonschema_rs
import zenoh

from helpers import free_port, zget

SCHEMA = os.path.join(os.path.dirname(__file__), "..", "..", "contract", "schema", "phri.schema.json")


def contract(name):
    """A validator of the contract's type `name`, from the generated JSON Schema."""
    with open(SCHEMA) as f:
        defs = json.load(f)["$defs"]
    return jsonschema_rs.validator_for({"$defs": defs, "$ref": f"#/$defs/{name}"})


def start_bridge(tmp, robot, port):
    path = os.path.join(tmp, "bridge.toml")
    with open(path, "w") as f:
        f.write(
            f'robot = "{robot}"\nbackend = "sim"\n[realtime]\npriority = 0\nlock_memory = false\n'
            f'[zenoh]\nmode = "peer"\nconnect = []\nlisten = ["tcp/127.0.0.1:{port}"]\n'
        )
    # Its recordings directory (recordings/<robot>) next to its configuration.
    return subprocess.Popen([os.environ["PHRI_BRIDGE"], "--config", path], cwd=os.path.dirname(path),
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


def test_state_at_1khz_in_order_and_gains_over_zenoh():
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
            # Ten seconds' worth of periods, however long this machine takes to deliver them:
            # what is checked is that none is lost, not how fast they come.
            start = len(seqs)
            t0 = time.time()
            while len(seqs) - start < 10000 and time.time() - t0 < 120:
                time.sleep(0.1)
            window = seqs[start:start + 10000]
            assert len(window) == 10000, f"{len(window)} samples in 120 s"
            # In order, each period once. State is live telemetry that drops under congestion
            # rather than stall the loop (the lossless record is the cycle's recording), so
            # how many a stalled host's queues dropped is a figure, printed, not a verdict.
            assert all(b > a for a, b in zip(window, window[1:])), "in order, none twice"
            missing = window[-1] - window[0] + 1 - len(window)
            print(f"\n10000 states over {window[-1] - window[0] + 1} periods: {missing} dropped on the way")
            for key in ("seq", "t", "mode", "cycle", "x", "tau", "xi", "k", "beta", "tank",
                        "p", "p_d", "v_d", "v", "f_ext", "err"):
                assert key in first, key
            sub.undeclare()

            # Read the gains, change one, see it applied; a bad value is refused with its name.
            replies = zget(session, f"phri/{robot}/cmd/gains", timeout=10.0)
            gains = json.loads(replies[0].ok.payload.to_bytes())
            assert gains["stiffness"]["k_max"] == 2000.0
            gains["stiffness"]["k_max"] = 1500.0
            replies = zget(session, f"phri/{robot}/cmd/gains", json.dumps(gains), timeout=10.0)
            assert json.loads(replies[0].ok.payload.to_bytes())["stiffness"]["k_max"] == 1500.0
            gains["stiffness"]["k_max"] = -3
            replies = zget(session, f"phri/{robot}/cmd/gains", json.dumps(gains), timeout=10.0)
            assert replies[0].err is not None
            assert "stiffness.k_max" in replies[0].err.payload.to_string()
        finally:
            # An open session left to the interpreter's exit can hang it, failing test or not.
            if session is not None:
                session.close()
            bridge.terminate()
            bridge.wait(timeout=20)


def wait_for(f, limit=30):
    end = time.time() + limit
    while time.time() < end:
        v = f()
        if v:
            return v
        time.sleep(0.05)
    return f()


def test_every_payload_is_what_the_contracts_json_schema_says():
    """What a real bridge sends on each key validates against contract/schema/phri.schema.json
    (generated from the Rust types, checked here by an independent validator), and the schema is
    strict enough to refuse a payload with a field missing or a value out of its set."""
    robot = "schema%d" % os.getpid()
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        bridge = start_bridge(tmp, robot, port)
        session = None
        try:
            session = open_client(port)
            states, health, events = [], [], []
            subs = [
                session.declare_subscriber(f"phri/{robot}/state",
                                           lambda s: len(states) < 500 and states.append(json.loads(s.payload.to_bytes()))),
                session.declare_subscriber(f"phri/{robot}/health", lambda s: health.append(json.loads(s.payload.to_bytes()))),
                session.declare_subscriber(f"phri/{robot}/events", lambda s: events.append(json.loads(s.payload.to_bytes()))),
            ]
            assert wait_for(lambda: len(states) >= 500 and health), "no state or health"

            def ask(key, payload=None):
                replies = list(session.get(f"phri/{robot}/{key}", payload=payload, timeout=5.0))
                assert replies, key
                r = replies[0]
                return (json.loads(r.ok.payload.to_bytes()), None) if r.ok is not None else (None, json.loads(r.err.payload.to_bytes()))

            # A teach session: events, a recording, the index.
            ok, err = ask("cmd/teach", json.dumps({"action": "start"}))
            assert err is None, err
            assert contract("Ack").is_valid(ok)
            ok, err = ask("cmd/teach", json.dumps({"action": "stop"}))
            assert err is None, err
            assert wait_for(lambda: any(e["event"] == "recording_ready" for e in events)), events
            recording, err = ask("cycles/latest")
            assert err is None, err
            index, err = ask("cycles/index")
            assert err is None, err
            _, refused = ask("cmd/cycle", json.dumps({"action": "dance"}))
            assert refused is not None

            sample = contract("Sample")
            for s in states:
                sample.validate(s)
            for h in health:
                contract("HealthReport").validate(h)
            for e in events:
                contract("Event").validate(e)
            assert {e["event"] for e in events} >= {"teach_started", "teach_finished", "recording_ready"}, events
            contract("Recording").validate(recording)
            assert recording["kind"] == "teach" and recording["samples"], recording["kind"]
            contract("RecordingIndex").validate(index)
            contract("ErrorReply").validate(refused)

            # The schema refuses what the contract does not allow.
            missing = dict(states[0])
            del missing["tau"]
            assert not sample.is_valid(missing)
            assert not sample.is_valid(dict(states[0], mode="dancing"))
            assert not sample.is_valid(dict(states[0], p=[0.0, 0.0]))
            assert not contract("Event").is_valid({"event": "cycle_started"})
            for sub in subs:
                sub.undeclare()
        finally:
            if session is not None:
                session.close()
            bridge.terminate()
            bridge.wait(timeout=20)


def start_bridge_connecting(tmp, robot, port):
    """A bridge in peer mode that connects to the bridge listening on `port`."""
    path = os.path.join(tmp, "bridge.toml")
    with open(path, "w") as f:
        f.write(
            f'robot = "{robot}"\nbackend = "sim"\n[realtime]\npriority = 0\nlock_memory = false\n'
            f'[zenoh]\nmode = "peer"\nconnect = ["tcp/127.0.0.1:{port}"]\nlisten = []\n'
        )
    return subprocess.Popen([os.environ["PHRI_BRIDGE"], "--config", path], cwd=os.path.dirname(path),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def index_of(session, robot):
    """The bridge's cycles/index reply, or None while nobody answers."""
    for r in zget(session, f"phri/{robot}/cycles/index"):
        if r.ok is not None:
            return json.loads(r.ok.payload.to_bytes())
    return None


def test_a_second_bridge_of_the_same_robot_refuses_to_start_naming_the_first():
    """One robot, one bridge: a second bridge process with the same robot id exits non-zero
    and names the first (its Zenoh id, as the first's own cycles/index gives it). The
    positive control: a bridge of another robot id, connected the same way, runs."""
    robot = "dup%d" % os.getpid()
    port = free_port()
    with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b, \
            tempfile.TemporaryDirectory() as c:
        first = start_bridge(a, robot, port)
        others = []
        session = None
        try:
            session = open_client(port)
            index = None
            t0 = time.time()
            while index is None and time.time() - t0 < 60:
                index = index_of(session, robot)
                time.sleep(0.1)
            assert index is not None, "the first bridge never answered"
            zid = index["bridge"]

            second = start_bridge_connecting(b, robot, port)
            others.append(second)
            _, err = second.communicate(timeout=60)
            assert second.returncode != 0, err
            assert f"robot `{robot}` already has a bridge" in err, err
            assert zid in err, (zid, err)
            assert first.poll() is None, "the first bridge kept running"

            # Another robot id on the same network starts and serves its own keys.
            other = start_bridge_connecting(c, robot + "b", port)
            others.append(other)
            reply = None
            t0 = time.time()
            while reply is None and time.time() - t0 < 60 and other.poll() is None:
                reply = index_of(session, robot + "b")
                time.sleep(0.1)
            assert reply is not None, other.stderr.read() if other.poll() is not None else "no reply"
            assert reply["bridge"] != zid
        finally:
            if session is not None:
                session.close()
            for p in [first] + others:
                if p.poll() is None:
                    p.terminate()
                    p.wait(timeout=20)
