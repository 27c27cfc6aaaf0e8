"""The secured Zenoh profile as `phri zenoh init` generates it (only the port is the test's):
TLS, one identity per process with a random password, and access control.

- Off loopback without it, the server and the bridge refuse to start, naming the flag for
  the explicit insecure mode.
- The server as the router serves a bridge over TLS and commands it; a viewer subscribes and
  reads recordings but its commands are refused; a bridge's identity may publish only under
  its own robot and command nothing; a wrong password does not connect.
- With a separate router (zenohd from the same router.json5, as docker-compose runs it), the
  server's identity commands the bridge through it.
"""
import json
import os
import re
import stat
import subprocess
import tempfile
import time
import urllib.error
import urllib.request

import pytest
import zenoh
import zenoh.ext

from helpers import ROOT, free_port, received, start_router, wait, zget

TOKEN = "secure-test-token-0123456789"


def rest(method, url, body=None):
    req = urllib.request.Request(url, method=method, data=body and json.dumps(body).encode(),
                                 headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


def rest_idempotent(method, url, body=None):
    """`rest` for a request that may be repeated (a read, a PUT of the same gains): over TLS the
    bridge's link to the router is sometimes dropped and re-opened within milliseconds
    (zenoh 1.10.2; see tests/python/test_hostile.py, Campaign.read), and a request caught in
    that moment answers 504 or 404. It is asked again, a few times."""
    for attempt in range(10):
        try:
            return rest(method, url, body)
        except urllib.error.HTTPError as e:
            if e.code not in (404, 504) or attempt == 9:
                raise
            time.sleep(0.3)


def init_profile(tmp, port, robots):
    """`phri zenoh init` into tmp/profile for these robots on this port."""
    profile = os.path.join(tmp, "profile")
    args = [os.environ["PHRI"], "zenoh", "init", profile, "--port", str(port)]
    for r in robots:
        args += ["--robot", r]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    assert "router.json5" in out, out
    return profile


def conf(profile, name):
    return zenoh.Config.from_file(os.path.join(profile, name))


def write_config(tmp, name, text):
    path = os.path.join(tmp, name)
    with open(path, "w") as f:
        f.write(text)
    return path


def bridge_toml(tmp, robot, zenoh_file):
    return write_config(tmp, f"bridge-{robot}.toml",
                        f'robot = "{robot}"\nbackend = "sim"\n[realtime]\npriority = 0\nlock_memory = false\n'
                        f'[zenoh]\nconfig_file = "{zenoh_file}"\n')


def server_toml(tmp, http, zenoh_file):
    return write_config(tmp, "server.toml",
                        f'[http]\nlisten = "127.0.0.1:{http}"\n[storage]\ndata_dir = "{tmp}/data"\n'
                        f'[zenoh]\nconfig_file = "{zenoh_file}"\n')


def start(args, cwd):
    """A process with its working directory (a bridge's recordings/) in the test's."""
    return subprocess.Popen([os.environ["PHRI"], *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, PHRI_TOKEN=TOKEN), cwd=cwd)


def stop(procs):
    for p in reversed(procs):
        p.terminate()
        p.wait(timeout=20)


def test_off_loopback_without_the_profile_both_processes_refuse_to_start():
    with tempfile.TemporaryDirectory() as tmp:
        cases = [
            (["server", "--data-dir", f"{tmp}/data", "--http", f"127.0.0.1:{free_port()}",
              "--zenoh-listen", "tcp/0.0.0.0:7447"], "tcp/0.0.0.0:7447"),
            (["bridge", "--robot", "x", "--connect", "tcp/192.0.2.1:7447", "--no-realtime"],
             "tcp/192.0.2.1:7447"),
        ]
        for args, endpoint in cases:
            for check in ([], ["--check"]):
                r = subprocess.run([os.environ["PHRI"], *args, *check], capture_output=True, text=True,
                                   timeout=30, env=dict(os.environ, PHRI_TOKEN=TOKEN))
                assert r.returncode != 0, (args, r.stdout)
                err = r.stderr.strip()
                assert len(err.splitlines()) == 1, f"one line: {err}"
                assert endpoint in err and "--insecure-zenoh" in err and "phri zenoh init" in err, err
            assert not os.path.exists(f"{tmp}/data"), "nothing was created before the refusal"
            # The explicit insecure mode is a flag away.
            r = subprocess.run([os.environ["PHRI"], *args, "--check", "--insecure-zenoh"], capture_output=True,
                               text=True, timeout=30, env=dict(os.environ, PHRI_TOKEN=TOKEN))
            assert r.returncode == 0, r.stderr


def test_init_writes_private_files_and_refuses_to_overwrite():
    with tempfile.TemporaryDirectory() as tmp:
        profile = init_profile(tmp, 7447, ["lwr", "arm2"])
        assert stat.S_IMODE(os.stat(profile).st_mode) == 0o700
        names = sorted(os.listdir(profile))
        assert names == sorted(["ca.pem", "ca-key.pem", "router.pem", "router-key.pem", "http.pem", "http-key.pem",
                                "users.txt", "router.json5",
                                "server.json5", "viewer.json5", "operator-lwr.json5", "operator-arm2.json5",
                                "bridge-lwr.json5", "bridge-arm2.json5"]), names
        for n in names:
            assert stat.S_IMODE(os.stat(os.path.join(profile, n)).st_mode) == 0o600, n
        users = dict(line.split(":") for line in open(os.path.join(profile, "users.txt")).read().split())
        assert set(users) == {"server", "viewer", "operator-lwr", "operator-arm2", "bridge-lwr", "bridge-arm2"}
        assert len(set(users.values())) == 6 and all(re.fullmatch("[0-9a-f]{48}", p) for p in users.values())
        # A second profile has other passwords (nothing is shipped or derived).
        os.makedirs(os.path.join(tmp, "b"))
        other = init_profile(os.path.join(tmp, "b"), 7447, ["lwr"])
        other_users = dict(line.split(":") for line in open(os.path.join(other, "users.txt")).read().split())
        assert other_users["server"] != users["server"]
        r = subprocess.run([os.environ["PHRI"], "zenoh", "init", profile], capture_output=True, text=True)
        assert r.returncode == 2 and "--force" in r.stderr, r.stderr
        assert dict(line.split(":") for line in open(os.path.join(profile, "users.txt")).read().split()) == users


def test_the_server_as_router_commands_its_bridge_and_nobody_else_does():
    with tempfile.TemporaryDirectory() as tmp:
        zport, http = free_port(), free_port()
        robot, other = "sec%d" % os.getpid(), "oth%d" % os.getpid()
        profile = init_profile(tmp, zport, [robot, other])
        procs = [start(["server", "--config", server_toml(tmp, http, f"{profile}/router.json5")], tmp)]
        base = f"http://127.0.0.1:{http}/api"
        sessions = []
        try:
            wait("the server", lambda: rest("GET", f"{base}/health"))
            procs.append(start(["bridge", "--config", bridge_toml(tmp, robot, f"{profile}/bridge-{robot}.json5")], tmp))
            wait("the robot over TLS", lambda: (lambda r: r["alive"] and r.get("state"))(
                rest("GET", f"{base}/robots/{robot}")))
            # Alive does not yet mean that every query route through the TLS router is in place.
            gains = wait("the gains over TLS", lambda: rest("GET", f"{base}/robots/{robot}/gains"), 20)
            gains["stiffness"]["k_max"] = 1800.0
            assert rest_idempotent("PUT", f"{base}/robots/{robot}/gains", gains)["stiffness"]["k_max"] == 1800.0

            viewer = zenoh.open(conf(profile, "viewer.json5"))
            sessions.append(viewer)
            states = []
            sub = viewer.declare_subscriber(f"phri/{robot}/state", lambda s: states.append(s))
            wait("state for the viewer", lambda: len(states) > 10, 20)
            sub.undeclare()
            # The robot's ROS 2 topics (docs/ros2.md) reach the viewer through the access
            # rules, and its graph: the server's node token for the robot.
            ros2 = {}
            sub = viewer.declare_subscriber(f"0/{robot}/**", lambda s: ros2.setdefault(str(s.key_expr), []).append(
                bytes(s.payload.to_bytes())))
            wait("ROS 2 joint states for the viewer", lambda: any("/joint_states/" in k for k in list(ros2)), 30)
            sub.undeclare()
            tokens = [str(r.ok.key_expr) for r in viewer.liveliness().get("@ros2_lv/0/**", timeout=5)
                      if r.ok is not None]
            assert any(t.endswith(f"/NN/%/%{robot}/phri") for t in tokens), tokens
            joint_states = next(k for k in ros2 if "/joint_states/" in k)
            # The latched robot_description from its publisher's cache, as a transient local
            # subscription reads it (the viewer's history query).
            described = []
            latched = zenoh.ext.declare_advanced_subscriber(
                viewer, f"0/{robot}/robot_description/**", lambda s: described.append(s),
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1))
            wait("the robot description from the cache", lambda: described, 30)
            latched.undeclare()
            # A query sent as a session opens can reach the router before the route to the
            # bridge's queryable does (test_interop.py's read_gains): asked again, at most
            # three times, as a client of an idempotent query would.
            index = wait("the viewer's recording index",
                         lambda: [r for r in zget(viewer, f"phri/{robot}/cycles/index", timeout=5.0) if r.ok is not None])
            assert index, "the viewer reads recordings"
            # A valid command from the viewer never reaches the bridge: no answer at all (the
            # same session's route to the same bridge answered the index just now).
            gains["stiffness"]["k_max"] = 1500.0
            answers = list(viewer.get(f"phri/{robot}/cmd/gains", payload=json.dumps(gains), timeout=3.0))
            assert not answers, "the router refuses the viewer's command"

            # Another robot's identity: it publishes under its own keys, and neither
            # impersonates this robot nor commands it (nor itself: only the server commands).
            impostor = zenoh.open(conf(profile, f"bridge-{other}.json5"))
            sessions.append(impostor)
            fake = json.dumps({"kind": "fault", "fault": {"code": "x", "message": "impersonated"}})
            marker = f"phri/{other}/probe-marker"
            got = received(viewer, f"phri/{robot}/events", impostor, marker,
                           lambda: impostor.put(f"phri/{robot}/events", fake))
            assert not any("impersonated" in g for g in got), got
            own = received(viewer, f"phri/{other}/events", impostor, marker,
                           lambda: impostor.put(f"phri/{other}/events", "own"))
            assert own == ["own"], f"a bridge publishes its own keys: {own}"
            for target in (robot, other):
                answers = list(impostor.get(f"phri/{target}/cmd/gains", payload=json.dumps(gains), timeout=3.0))
                assert not answers, f"a bridge identity commands phri/{target}"
            # Nor does it publish on the robot's ROS 2 topics: only the server does. What
            # arrives there while it tries is the server's own CDR, never its bytes.
            seen = []
            watch = viewer.declare_subscriber(joint_states, lambda s: seen.append(bytes(s.payload.to_bytes())))
            received(viewer, f"phri/{other}/events", impostor, marker,
                     lambda: [impostor.put(joint_states, b"impersonated") for _ in range(20)])
            watch.undeclare()
            assert seen and b"impersonated" not in seen, "a bridge identity published a ROS 2 topic"
            assert rest_idempotent("GET", f"{base}/robots/{robot}/gains")["stiffness"]["k_max"] == 1800.0

            # Teleop: only this robot's operator identity's samples reach the bridge; the
            # viewer's, another bridge's and the other robot's operator's, sent first, are
            # never counted (docs/teleop.md). What is counted
            # is every sample that reached the bridge, taken or dropped as stale or malformed:
            # on a stalled host a sample can arrive older than `teleop.max_age`.
            def teleop_arrived():
                h = rest("GET", f"{base}/robots/{robot}").get("health") or {}
                return sum(
                    h.get(k, 0)
                    for k in ("teleop_received", "teleop_stale", "teleop_rejected", "teleop_refused")
                )
            seq = [0]
            # Each sample blocks rather than drops on a full queue, here and at every hop: the
            # check below is that all 50 of the operator's arrive (a put's default, drop, lost
            # some on a loaded host's TLS link, the warm run of 4700f05).
            def put_teleop(session, n=50):
                for _ in range(n):
                    seq[0] += 1
                    session.put(f"phri/{robot}/teleop",
                                json.dumps({"seq": seq[0], "stamp_ns": time.time_ns(), "force": [0.0, 0.0, 0.0]}),
                                congestion_control=zenoh.CongestionControl.BLOCK)
            operator = zenoh.open(conf(profile, f"operator-{robot}.json5"))
            sessions.append(operator)
            # The other robot's operator: it may jog that robot, never this one.
            foreign_operator = zenoh.open(conf(profile, f"operator-{other}.json5"))
            sessions.append(foreign_operator)
            # Zenoh propagates a new session's routes asynchronously: what it puts before its
            # route to the bridge's subscriber is in place reaches nobody (ci39 lost all 50 so).
            # The operator sends one sample at a time until the bridge has one, as a remote
            # operator's stream would: `wait` polls, and a new sample goes out every 2 s until
            # one has arrived (a resend's cadence, not a verdict: a first sample lost to the
            # missing route was once never followed by another, stress run 3 on b3fe69b).
            probe = {"sent": -1.0, "before": 0}
            def route_in_place():
                if teleop_arrived() > probe["before"] and probe["sent"] >= 0:
                    return True
                if time.monotonic() - probe["sent"] >= 2.0 or probe["sent"] < 0:
                    probe["before"] = teleop_arrived()
                    put_teleop(operator, 1)
                    probe["sent"] = time.monotonic()
                return False
            wait("the operator's route to the bridge", route_in_place, 120)
            before = teleop_arrived()
            put_teleop(viewer)
            put_teleop(impostor)
            put_teleop(foreign_operator)
            put_teleop(operator)
            seen = [before]
            def all_fifty():
                seen[0] = teleop_arrived()
                return seen[0] if seen[0] >= before + 50 else None
            try:
                after = wait("the operator's samples", all_fifty, 20)
            except AssertionError as e:
                raise AssertionError(f"{e}: {seen[0] - before} of the operator's 50 arrived") from None
            assert after == before + 50, f"{after - before} arrived: only the operator's 50 may"

            # Bursts of queries through the encrypted link (issue 34): 300 back-to-back reads of
            # the gains, then 4 clients at once, all answered 200. Over zenoh 1.10.2's TLS link
            # such bursts broke the link and re-opened it (eclipse-zenoh/zenoh#2557: 42 x 404 and
            # 4 x 504 in 300; 55-81 x 404 in 2400 with 8 clients); the profile is on QUIC.
            import collections
            import threading
            statuses = collections.Counter()

            def read(n):
                for _ in range(n):
                    req = urllib.request.Request(f"{base}/robots/{robot}/gains",
                                                 headers={"Authorization": f"Bearer {TOKEN}"})
                    try:
                        with urllib.request.urlopen(req, timeout=30) as r:
                            statuses[r.status] += 1
                    except urllib.error.HTTPError as e:
                        statuses[e.code] += 1
            read(300)
            clients = [threading.Thread(target=read, args=(100,)) for _ in range(4)]
            for t in clients:
                t.start()
            for t in clients:
                t.join()
            assert statuses == {200: 700}, dict(statuses)

            # A wrong password does not connect, where the same file with its own password
            # does (the positive control: the same router, port, certificate and user).
            with open(os.path.join(profile, "viewer.json5")) as f:
                good = f.read()
            bad = re.sub(r'"password": "[0-9a-f]+"', '"password": "wrong-password"', good)
            assert "wrong-password" in bad
            zenoh.open(zenoh.Config.from_json5(good)).close()
            try:
                s = zenoh.open(zenoh.Config.from_json5(bad))
            except zenoh.ZError:
                s = None
            if s is not None:
                s.close()
                raise AssertionError("a wrong password connected")
        finally:
            for s in sessions:
                s.close()
            stop(procs)


@pytest.mark.router
def test_with_a_separate_router_only_the_servers_identity_commands():
    with tempfile.TemporaryDirectory() as tmp:
        zport, http = free_port(), free_port()
        robot = "rtr%d" % os.getpid()
        profile = init_profile(tmp, zport, [robot])
        router = start_router(os.path.join(profile, "router.json5"), os.path.join(tmp, "router.log"))
        procs = []
        try:
            procs.append(start(["server", "--config", server_toml(tmp, http, f"{profile}/server.json5")], tmp))
            base = f"http://127.0.0.1:{http}/api"
            wait("the server", lambda: rest("GET", f"{base}/health"))
            procs.append(start(["bridge", "--config", bridge_toml(tmp, robot, f"{profile}/bridge-{robot}.json5")], tmp))
            wait("the robot through the router", lambda: (lambda r: r["alive"] and r.get("state"))(
                rest("GET", f"{base}/robots/{robot}")))
            gains = wait("the gains through the router", lambda: rest("GET", f"{base}/robots/{robot}/gains"), 20)
            gains["stiffness"]["k_max"] = 1700.0
            assert rest_idempotent("PUT", f"{base}/robots/{robot}/gains", gains)["stiffness"]["k_max"] == 1700.0
        finally:
            stop(procs)
            router.terminate()
            router.wait(timeout=20)


def test_compose_gives_each_container_only_its_own_key():
    """docker-compose.yml's services against what `phri zenoh init --split` (zenoh-init's
    command, run here as written) puts in each volume: no service but zenoh-init mounts the
    CA's key, each holds only its own private key, and each finds the files its
    configuration names in its own volume."""
    import yaml
    compose = yaml.safe_load(open(os.path.join(ROOT, "docker-compose.yml")))
    services = compose["services"]
    init = services["zenoh-init"]
    assert init["command"][:2] == ["zenoh", "init"] and "--split" in init["command"], init["command"]
    with tempfile.TemporaryDirectory() as tmp:
        args = list(init["command"])
        out = args[2]
        args[2] = os.path.join(tmp, "out")
        subprocess.run([os.environ["PHRI"], *args], check=True, capture_output=True, text=True)
        # Where zenoh-init mounts each volume is what it writes there.
        written = {}
        for v in init["volumes"]:
            volume, at = v.split(":")[:2]
            assert at.startswith(out + "/"), v
            written[volume] = sorted(os.listdir(os.path.join(tmp, "out", at[len(out) + 1:])))
        assert written["zenoh-ca"] == ["ca-key.pem", "ca.pem"], written
        own_keys = {"zenohd": ["router-key.pem"], "server": ["http-key.pem"], "bridge": []}
        for name, service in services.items():
            if name == "zenoh-init":
                continue
            files = [f for v in service.get("volumes", []) for f in written.get(v.split(":")[0], [])]
            keys = sorted(f for f in files if f.endswith("-key.pem"))
            assert keys == own_keys[name], f"{name} holds {keys}"
            assert all(v.endswith(":ro") for v in service.get("volumes", []) if v.split(":")[0] in written), name
            assert service.get("read_only") is True, f"{name}: a writable root filesystem"
        # Each finds what its configuration names, in its own volume, mounted at /srv/phri/zenoh.
        mounted = lambda service: [f for v in services[service]["volumes"] if v.split(":")[1] == "/srv/phri/zenoh"
                                   for f in written[v.split(":")[0]]]
        assert "router.json5" in mounted("zenohd") and "users.txt" in mounted("zenohd")
        assert {"server.json5", "http.pem", "http-key.pem", "ca.pem"} <= set(mounted("server"))
        assert {"bridge-lwr.json5", "ca.pem"} <= set(mounted("bridge"))
        for name, text in [("server", "config/compose/server.toml"), ("bridge", "config/compose/bridge.toml")]:
            for ref in re.findall(r'"zenoh/([^"]+)"', open(os.path.join(ROOT, text)).read()):
                assert ref in mounted(name), f"{text} names zenoh/{ref}, not in {name}'s volume"
