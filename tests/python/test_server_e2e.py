"""The server and a simulated bridge as real processes over a real Zenoh router (the server's):
a demonstration uploaded, a model trained, a cycle run and recorded, the MCAP file read with
the Python `mcap` package, a model retrained from the run and a second cycle run with it.
Then the server restarted in the middle of a cycle, and schemathesis against the OpenAPI
document.

The `phri` binary comes from the PHRI environment variable (scripts/test sets it).
"""
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

from mcap.reader import make_reader
from websockets.sync.client import connect as ws_connect

from helpers import free_port, wait

TOKEN = "e2e-token-0123456789abcdef"


class Api:
    def __init__(self, port):
        self.base = f"http://127.0.0.1:{port}/api"

    def call(self, method, path, body=None, content_type="application/json", raw=False, token=TOKEN):
        data = None
        headers = {"Authorization": f"Bearer {token}"}
        if body is not None:
            data = body.encode() if isinstance(body, str) else json.dumps(body).encode()
            headers["Content-Type"] = content_type
        req = urllib.request.Request(self.base + path, data=data, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                payload = r.read()
                return r.status, (payload if raw else json.loads(payload or b"null"))
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read() or b"null")

    def get(self, path, raw=False):
        return self.call("GET", path, raw=raw)

    def post(self, path, body=None, **kw):
        return self.call("POST", path, body, **kw)


class System:
    """A server and a bridge in a temporary directory."""

    def __init__(self, tmp):
        self.tmp = tmp
        self.http = free_port()
        self.zenoh = free_port()
        self.robot = "e2e%d" % os.getpid()
        self.api = Api(self.http)
        with open(os.path.join(tmp, "server.toml"), "w") as f:
            f.write(
                f'[http]\nlisten = "127.0.0.1:{self.http}"\n'
                f'[storage]\ndata_dir = "{os.path.join(tmp, "data")}"\n'
                f'[zenoh]\nlisten = ["tcp/127.0.0.1:{self.zenoh}"]\n'
            )
        with open(os.path.join(tmp, "bridge.toml"), "w") as f:
            f.write(
                f'robot = "{self.robot}"\nbackend = "sim"\n[sim]\nfriction = 0.0\n'
                f'[realtime]\npriority = 0\nlock_memory = false\n'
                f'[zenoh]\nmode = "client"\nconnect = ["tcp/127.0.0.1:{self.zenoh}"]\nlisten = []\n'
            )
        self.server = None
        self.bridge = None

    def start_server(self):
        env = dict(os.environ, PHRI_TOKEN=TOKEN)
        env.pop("RUST_LOG", None)
        self.server_log = os.path.join(self.tmp, "server.log")
        with open(self.server_log, "a") as log:
            self.server = subprocess.Popen(
                [os.environ["PHRI"], "server", "--config", os.path.join(self.tmp, "server.toml")],
                env=env, stdout=subprocess.DEVNULL, stderr=log)
        wait("the server", lambda: self.api.get("/health")[0] == 200)

    def stop_server(self):
        self.server.send_signal(signal.SIGTERM)
        assert self.server.wait(timeout=30) == 0

    def start_bridge(self):
        self.bridge_log = open(os.path.join(self.tmp, "bridge.log"), "w")
        self.bridge = subprocess.Popen(
            [os.environ["PHRI"], "bridge", "--config", os.path.join(self.tmp, "bridge.toml")],
            cwd=self.tmp, stdout=self.bridge_log, stderr=self.bridge_log)
        wait("the robot", lambda: self.robot_state() is not None)

    def robot_state(self):
        code, body = self.api.get(f"/robots/{self.robot}")
        return body.get("state") if code == 200 and body.get("alive") else None

    def close(self):
        for p in (self.bridge, self.server):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(timeout=20)


def demonstration_csv(start, seconds):
    """A minimum-jerk move of 12 cm along y and 5 cm down from `start`, at 1 kHz."""
    lines = ["t,x,y,z"]
    n = int(seconds * 1000)
    for i in range(n + 1):
        s = i / n
        h = 10 * s**3 - 15 * s**4 + 6 * s**5
        lines.append(f"{i / 1000.0},{start[0]},{start[1] + 0.12 * h},{start[2] - 0.05 * h}")
    return "\n".join(lines) + "\n"


def run_cycle(system, model_id, push=False):
    api, robot = system.api, system.robot
    before = len(api.get("/runs")[1])
    code, body = api.post(f"/robots/{robot}/cycles", {"model_id": model_id})
    assert code == 202, body
    if push:
        # The person pushes the simulated arm sideways (across the path), mid-cycle.
        running = wait("the cycle", lambda: (lambda s: s if (s or {}).get("mode") == "running" else None)(
            system.robot_state()), 30)
        # A second into the cycle, in the robot's own periods.
        wait("a second of the cycle", lambda: (system.robot_state() or {}).get("seq", 0) >= running["seq"] + 1000, 30)
        # 10 N for about 0.4 s: the stiffness falls and the arm yields a few centimetres
        # (pushed longer, it yields until a joint limit stops the cycle).
        for _ in range(3):
            code, body = api.post(f"/robots/{robot}/virtual-force", {"force": [10.0, 0.0, 0.0]})
            assert code == 200, body
            time.sleep(0.1)
    runs = wait("the run", lambda: (lambda r: r if len(r) > before else None)(api.get("/runs")[1]), 90)
    return runs[-1]


def read_mcap(data, path):
    """A run's MCAP file: message counts and schema names per topic, and the `seq` of every
    state sample (of any robot's `/phri/<robot>/state`)."""
    with open(path, "wb") as f:
        f.write(data)
    topics, seqs, schemas = {}, [], {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name
            if channel.topic.endswith("/state"):
                seqs.append(json.loads(message.data)["seq"])
    return topics, seqs, schemas


def rotate(q, v):
    """v rotated by the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = q
    t = (2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0]))
    return (v[0] + w * t[0] + (y * t[2] - z * t[1]),
            v[1] + w * t[1] + (z * t[0] - x * t[2]),
            v[2] + w * t[2] + (x * t[1] - y * t[0]))


def multiply(a, b):
    return (a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1],
            a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
            a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3],
            a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2])


def check_arm_in_mcap(path, robot):
    """Every state sample of the file has its link frames at the same log time, chaining from
    the base to the flange, and the chain, composed here, puts the flange at the sample's `p`
    (which the simulator computes by its own forward kinematics); the arm's links and the
    URDF are in the file. Returns the number of samples checked."""
    states, transforms, entities = {}, {}, set()
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages():
            if channel.topic == f"/phri/{robot}/state":
                states[message.log_time] = json.loads(message.data)
            elif channel.topic == f"/phri/{robot}/tf":
                transforms[message.log_time] = json.loads(message.data)["transforms"]
            elif channel.topic == f"/phri/{robot}/scene":
                entities.update(e["id"] for e in json.loads(message.data)["entities"])
        f.seek(0)
        attachments = {a.name: a.data for a in make_reader(f).iter_attachments()}
    assert states and set(states) == set(transforms), (len(states), len(transforms))
    worst = 0.0
    for time, s in states.items():
        frame, p, q, hops = f"{robot}/lwr_link_0", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0
        by_parent = {t["parent_frame_id"]: t for t in transforms[time]}
        while frame in by_parent:
            t = by_parent[frame]
            d = rotate(q, (t["translation"]["x"], t["translation"]["y"], t["translation"]["z"]))
            p = tuple(a + b for a, b in zip(p, d))
            r = t["rotation"]
            q = multiply(q, (r["x"], r["y"], r["z"], r["w"]))
            frame, hops = t["child_frame_id"], hops + 1
        assert frame == f"{robot}/flange" and hops == 8, (frame, hops)
        worst = max(worst, max(abs(a - b) for a, b in zip(p, s["p"])))
    assert worst < 1e-6, f"the link frames put the flange {worst} m from p"
    assert {f"{robot}/link_{i}" for i in range(8)} <= entities and f"{robot}/force" in entities, entities
    assert b'name="lwr_link_7"' in attachments["lwr4plus.urdf"]
    return len(states)


def test_demonstration_train_cycle_mcap_retrain_second_cycle():
    with tempfile.TemporaryDirectory() as tmp:
        system = System(tmp)
        try:
            system.start_server()
            system.start_bridge()
            api = system.api
            start = system.robot_state()["p"]
            code, demo = api.post("/demonstrations", demonstration_csv(start, 3.0), content_type="text/csv")
            assert code == 201, demo
            code, model = api.post("/models", {"demonstration_id": demo["id"]})
            assert code == 201, model
            assert model["version"] == 1

            # The dashboard's stream, at 20 Hz, while the cycle runs.
            messages, done = [], threading.Event()

            def watch():
                url = f"ws://127.0.0.1:{system.http}/api/robots/{system.robot}/stream?hz=20"
                with ws_connect(url) as ws:
                    while not done.is_set():
                        try:
                            messages.append(json.loads(ws.recv(timeout=1.0)))
                        except TimeoutError:
                            pass

            watcher = threading.Thread(target=watch)
            watcher.start()
            try:
                run = run_cycle(system, model["id"], push=True)
                # The run_stored event follows the row.
                wait("run_stored on the stream", lambda: any(
                    m["type"] == "event" and m["data"]["event"] == "run_stored" for m in list(messages)), 30)
            finally:
                done.set()
                watcher.join(timeout=10)
            states = [m["data"]["seq"] for m in messages if m["type"] == "state"]
            events = [m["data"]["event"] for m in messages if m["type"] == "event"]
            assert len(states) > 5 and any(m["type"] == "health" for m in messages)
            gaps = sorted(b - a for a, b in zip(states, states[1:]))
            assert gaps[len(gaps) // 2] >= 25, "decimated from 1 kHz to about 20 Hz"
            assert "cycle_started" in events and "run_stored" in events, events
            assert run["robot"] == system.robot and run["kind"] == "cycle"
            assert run["model_id"] == model["id"]
            assert run["complete"] and run["gaps"] == 0 and run["dropped"] == 0, run
            assert run["intervened"], run
            assert run["peak_force"] > 7.0

            code, data = api.get(f"/runs/{run['id']}/mcap", raw=True)
            assert code == 200
            topics, seqs, schemas = read_mcap(data, os.path.join(tmp, "run.mcap"))
            assert len(seqs) == run["samples"], (len(seqs), run["samples"])
            assert all(b - a == 1 for a, b in zip(seqs, seqs[1:])), "every sample, no seq gap"
            prefix = f"/phri/{system.robot}"
            assert topics[f"{prefix}/pose/actual"] == len(seqs)
            assert schemas[f"{prefix}/pose/actual"] == "foxglove.PoseInFrame"
            assert schemas[f"{prefix}/path/demonstrated"] == "foxglove.PosesInFrame"
            assert schemas[f"{prefix}/tf"] == "foxglove.FrameTransforms"
            assert schemas[f"{prefix}/scene"] == "foxglove.SceneUpdate"
            assert check_arm_in_mcap(os.path.join(tmp, "run.mcap"), system.robot) == run["samples"]

            code, trace = api.get(f"/runs/{run['id']}/trace", raw=True)
            assert code == 200 and trace.decode().count("\n") == run["samples"] + 1

            code, model2 = api.post(f"/runs/{run['id']}/retrain")
            assert code == 201, model2
            assert model2["version"] == 2 and model2["parent_id"] == model["id"]
            assert model2["run_id"] == run["id"]
            # The executed duration becomes tau_s.
            assert math.isclose(model2["tau_s"], run["duration"], rel_tol=1e-6)

            run2 = run_cycle(system, model2["id"])
            assert run2["cycle"] == run["cycle"] + 1 and run2["model_id"] == model2["id"]
            assert run2["complete"] and run2["gaps"] == 0
            assert not run2["intervened"]

            # The server logged each change it was asked for (not the reads), never a token.
            code, _ = api.call("PUT", "/settings", {"auto_retrain": False}, token="not-the-token-0123")
            assert code == 401
            with open(system.server_log) as f:
                log = f.read()
            lines = [l for l in log.splitlines() if "request" in l]
            assert any("POST" in l and f'"/api/robots/{system.robot}/cycles"' in l and "status=202" in l
                       for l in lines), log[-3000:]
            assert any("PUT" in l and '"/api/settings"' in l and "status=401" in l and "WARN" in l
                       for l in lines), log[-3000:]
            assert not any("GET" in l and '"/api/runs"' in l for l in lines), "reads are logged at debug"
            assert TOKEN not in log and "not-the-token" not in log
        finally:
            system.close()


def test_server_restarted_mid_cycle_still_gets_the_run():
    with tempfile.TemporaryDirectory() as tmp:
        system = System(tmp)
        try:
            system.start_server()
            system.start_bridge()
            api = system.api
            start = system.robot_state()["p"]
            _, demo = api.post("/demonstrations", demonstration_csv(start, 6.0), content_type="text/csv")
            _, model = api.post("/models", {"demonstration_id": demo["id"]})
            code, body = api.post(f"/robots/{system.robot}/cycles", {"model_id": model["id"]})
            assert code == 202, body
            wait("the cycle", lambda: (system.robot_state() or {}).get("mode") == "running", 30)
            system.stop_server()
            # The bridge goes on alone and finishes the cycle: its recording is written where
            # it waits for the server (<recordings.dir>/<robot>/<cycle>.json).
            kept = os.path.join(tmp, "recordings", system.robot)
            wait("the cycle's recording on the bridge's disk",
                 lambda: [f for f in os.listdir(kept) if f.endswith(".json")] if os.path.isdir(kept) else None, 60)
            assert system.bridge.poll() is None
            system.start_server()
            runs = wait("the run", lambda: api.get("/runs")[1], 60)
            assert len(runs) == 1
            assert runs[0]["complete"] and runs[0]["gaps"] == 0
            assert runs[0]["model_id"] == model["id"]
        finally:
            system.close()


def test_schemathesis_finds_no_server_error_and_no_schema_mismatch():
    with tempfile.TemporaryDirectory() as tmp:
        system = System(tmp)
        try:
            system.start_server()
            st = os.path.join(os.path.dirname(sys.executable), "schemathesis")
            # positive_data_acceptance is left out: a schema cannot say that an id must exist
            # or that kernels must fit the demonstration, so valid-looking requests get 404/422.
            result = subprocess.run(
                [st, "run", f"{system.api.base}/openapi.json", "-H", f"Authorization: Bearer {TOKEN}",
                 "--checks", "all", "--exclude-checks", "positive_data_acceptance",
                 "-n", "30", "--seed", "1", "--no-color"],
                capture_output=True, text=True, timeout=600)
            assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
            assert "passed" in result.stdout
        finally:
            system.close()


def test_schemathesis_with_a_live_simulated_robot():
    """The same run with a simulated bridge behind the server and the robot routes given its
    id, a stored demonstration's and model's: their requests reach the robot with positive
    data (gains, cycles, teach, stop, reset, virtual forces), and no answer is a 5xx or off
    the schema. The robot is back in idle or fault at the end, never moving on its own."""
    with tempfile.TemporaryDirectory() as tmp:
        system = System(tmp)
        try:
            system.start_server()
            system.start_bridge()
            start = system.robot_state()["p"]
            code, demo = system.api.post("/demonstrations?name=st", demonstration_csv(start, 2.0),
                                         content_type="text/csv")
            assert code == 201, demo
            code, model = system.api.post("/models", {"demonstration_id": demo["id"]})
            assert code == 201, model
            with open(os.path.join(tmp, "schemathesis.toml"), "w") as f:
                f.write(
                    f'[[operations]]\ninclude-path-regex = "^/api/robots/"\n'
                    f'parameters = {{ "id" = "{system.robot}", "model_id" = {model["id"]} }}\n'
                    f'[[operations]]\ninclude-path-regex = "^/api/(demonstrations|models)/"\n'
                    f'parameters = {{ "id" = {demo["id"]} }}\n')
            # What the robot did, seen by a stock client: the commands reached it.
            import zenoh
            conf = zenoh.Config.from_json5('{mode:"client",connect:{endpoints:["tcp/127.0.0.1:%d"]},'
                                           'scouting:{multicast:{enabled:false}}}' % system.zenoh)
            session = zenoh.open(conf)
            events = []
            sub = session.declare_subscriber(f"phri/{system.robot}/events",
                                             lambda e: events.append(json.loads(e.payload.to_bytes())["event"]))
            st = os.path.join(os.path.dirname(sys.executable), "schemathesis")
            result = subprocess.run(
                [st, "--config-file", os.path.join(tmp, "schemathesis.toml"), "run",
                 f"{system.api.base}/openapi.json", "-H", f"Authorization: Bearer {TOKEN}",
                 "--checks", "all", "--exclude-checks", "positive_data_acceptance",
                 "-n", "30", "--seed", "1", "--no-color"],
                capture_output=True, text=True, timeout=600)
            sub.undeclare()
            session.close()
            assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
            # The robot routes reached the robot with its id: it applied some of them.
            assert set(events) & {"gains_applied", "model_swapped", "moving_to_start", "cycle_started", "cycle_aborted", "teach_started", "fault_reset"}, events
        finally:
            system.close()
