"""Several robots on one router (issue 15): two simulated bridges, `lwr-a` and `lwr-b`, one
server (the router), as real processes.

REST lists both; a cycle started on one never moves the other (its measured and desired
positions stay where they were, seen through Zenoh at the full rate, and it records nothing);
runs and MCAP files are per robot. The dashboard's switch between them is in
dashboard/tests/e2e.mjs.
"""
import json
import os
import subprocess
import tempfile
import threading

import zenoh

from helpers import free_port, wait
from test_server_e2e import TOKEN, Api, demonstration_csv, read_mcap

ROBOTS = ("lwr-a", "lwr-b")


def start(args, log, cwd):
    env = dict(os.environ, PHRI_TOKEN=TOKEN)
    env.pop("RUST_LOG", None)
    return subprocess.Popen([os.environ["PHRI"], *args], env=env, cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=open(log, "w"))


def test_two_robots_one_router_nothing_crosses():
    with tempfile.TemporaryDirectory() as tmp:
        http, zport = free_port(), free_port()
        api = Api(http)
        with open(os.path.join(tmp, "server.toml"), "w") as f:
            f.write(f'[http]\nlisten = "127.0.0.1:{http}"\n[storage]\ndata_dir = "{tmp}/data"\n'
                    f'[zenoh]\nlisten = ["tcp/127.0.0.1:{zport}"]\n')
        procs = [start(["server", "--config", f"{tmp}/server.toml"], f"{tmp}/server.log", tmp)]
        sessions = []
        try:
            wait("the server", lambda: api.get("/health")[0] == 200)
            for robot in ROBOTS:
                # The default [zenoh] of a bridge, with the test's port; each its own
                # directory, so recordings stay apart as on two robot PCs.
                os.makedirs(f"{tmp}/{robot}")
                with open(f"{tmp}/{robot}/bridge.toml", "w") as f:
                    f.write(f'robot = "{robot}"\nbackend = "sim"\n[sim]\nfriction = 0.0\n'
                            f'[realtime]\npriority = 0\nlock_memory = false\n'
                            f'[zenoh]\nconnect = ["tcp/127.0.0.1:{zport}"]\n')
                procs.append(start(["bridge", "--config", "bridge.toml"], f"{tmp}/{robot}/bridge.log",
                                   f"{tmp}/{robot}"))
            listed = wait("both robots", lambda: (lambda r: r if {x["id"] for x in r if x["alive"]} == set(ROBOTS)
                                                  else None)(api.get("/robots")[1]))
            assert sorted(r["id"] for r in listed) == sorted(ROBOTS), listed
            for robot in ROBOTS:
                wait(f"{robot}'s state", lambda: api.get(f"/robots/{robot}")[1].get("state"))

            # Everything lwr-b publishes while lwr-a runs, from a stock client session.
            session = zenoh.open(zenoh.Config.from_json5(json.dumps(
                {"mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{zport}"]}})))
            sessions.append(session)
            b_states, b_events, lock = [], [], threading.Lock()

            def on_b(s):
                v = json.loads(s.payload.to_bytes())
                with lock:
                    b_states.append(v)
            session.declare_subscriber("phri/lwr-b/state", on_b)
            session.declare_subscriber("phri/lwr-b/events", lambda s: b_events.append(s.payload.to_string()))
            wait("lwr-b's state through Zenoh", lambda: len(b_states) > 100, 20)

            runs = {}
            for robot, other in (("lwr-a", "lwr-b"), ("lwr-b", "lwr-a")):
                start_p = api.get(f"/robots/{robot}")[1]["state"]["p"]
                code, demo = api.post("/demonstrations", demonstration_csv(start_p, 2.0), content_type="text/csv")
                assert code == 201, demo
                code, model = api.post("/models", {"demonstration_id": demo["id"]})
                assert code == 201, model
                other_before = api.get(f"/robots/{other}")[1]["state"]
                with lock:
                    b_states.clear()
                b_events.clear()
                before = len(api.get("/runs")[1])
                code, body = api.post(f"/robots/{robot}/cycles", {"model_id": model["id"]})
                assert code == 202, body
                stored = wait(f"{robot}'s run", lambda: (lambda r: r if len(r) > before else None)(
                    api.get("/runs")[1]), 90)
                assert len(stored) == before + 1, "one run, of the robot that ran"
                run = stored[-1]
                assert run["robot"] == robot and run["complete"] and run["gaps"] == 0, run
                runs[robot] = run
                other_after = api.get(f"/robots/{other}")[1]["state"]
                assert other_after["mode"] == "idle" and other_after["cycle"] == other_before["cycle"], other_after
                if other == "lwr-b":
                    # Every period of lwr-b during lwr-a's cycle: idle, holding where it was.
                    with lock:
                        seen = list(b_states)
                    assert len(seen) > 1000, len(seen)
                    assert {s["mode"] for s in seen} == {"idle"}
                    for s in seen:
                        moved = max(abs(a - b) for a, b in zip(s["p"], other_before["p"]))
                        assert moved < 1e-4, f"lwr-b moved {moved} m while lwr-a ran"
                        assert s["p_d"] == seen[0]["p_d"], "lwr-b's reference changed"
                    assert not [e for e in b_events if "cycle" in e], b_events

            # Runs and MCAP files are per robot: each file names its robot and holds only that
            # robot's samples.
            assert runs["lwr-a"]["cycle"] == 1 and runs["lwr-b"]["cycle"] == 1
            for robot, run in runs.items():
                code, data = api.get(f"/runs/{run['id']}/mcap", raw=True)
                assert code == 200
                topics, seqs, _ = read_mcap(data, f"{tmp}/{robot}.mcap")
                assert len(seqs) == run["samples"]
                from mcap.reader import make_reader
                with open(f"{tmp}/{robot}.mcap", "rb") as f:
                    meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
                assert any(m.get("robot") == robot for m in meta.values()), meta
            files = sorted(os.listdir(f"{tmp}/data/runs"))
            assert len(files) == 2 and all(any(r in n for n in files) for r in ROBOTS), files
        finally:
            for s in sessions:
                s.close()
            for p in reversed(procs):
                p.terminate()
                p.wait(timeout=30)
