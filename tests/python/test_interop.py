"""Every stock Zenoh session with an identity sees the robot, in every mode a user may start it
in (issue 15), and one without an identity gets nothing (issue 34).

Two deployments, each with a simulated bridge in its default configuration:

- `phri up`: the server is the router, on loopback, plain TCP, with `phri up`'s own profile
  (data/zenoh: passwords and access control);
- docker-compose's: a standalone router (`zenohd -c router.json5`, here `phri zenoh router`, helpers.router_command) from `phri zenoh init`, the server
  and the bridge its clients, over TLS with passwords and access control.

Against each, the official Python client with the viewer's file as a client and as a peer,
and the Rust zenoh crate as a peer (examples/zenoh_peer.rs), subscribe to `state` for 3 s and
must see the periods of that window in order (how many it lacks is printed), and read
`cmd/gains` with the server's identity. docs/topics.md shows each snippet.
"""
import json
import os
import re
import subprocess
import tempfile
import time

import pytest
import zenoh

from helpers import ROOT, free_port, get, start_router, wait
from test_secure_profile import TOKEN, bridge_toml, init_profile, rest, server_toml, start, stop

SECONDS = 3.0
EXAMPLE = os.path.join(ROOT, "target", "release", "examples", "zenoh_peer")


def python_client(conf, robot, gains_conf=None):
    """What a Python session opened from `conf` receives of `state` over SECONDS of the robot's
    periods (from its first sample) and its answer to a `cmd/gains` GET (through `gains_conf` when the reading identity
    is another one), in the shape examples/zenoh_peer.rs prints."""
    session = zenoh.open(conf)
    try:
        seqs = []
        sub = session.declare_subscriber(
            f"phri/{robot}/state", lambda s: seqs.append(json.loads(s.payload.to_bytes())["seq"]))
        wait("the first state sample", lambda: seqs, 20)
        # SECONDS of the robot's own periods (1 kHz), however long they take to arrive.
        wait(f"{SECONDS} s of the robot's state", lambda: seqs[-1] >= seqs[0] + SECONDS * 1000, 120)
        sub.undeclare()
        window = list(seqs)
        reader = zenoh.open(gains_conf) if gains_conf is not None else session
        try:
            gains = read_gains(reader, robot)
        finally:
            if reader is not session:
                reader.close()
    finally:
        session.close()
    return summary(window, gains)


def read_gains(session, robot, attempts=3, timeout=5.0):
    """The robot's gains through `session`. A query sent the moment a session opens can reach
    a router before the route to the bridge's queryable does (seen once in a few CI runs with a
    fresh client session through the standalone router), so a read that finds nobody is asked again, as any
    client of an idempotent query would; a reply, or an error reply, ends it."""
    for attempt in range(attempts):
        for reply in session.get(f"phri/{robot}/cmd/gains", timeout=timeout):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            return {"error": reply.err.payload.to_string()}
        if attempt + 1 < attempts:
            time.sleep(0.5)
    return {"error": "no reply"}


def summary(seqs, gains):
    span = seqs[-1] - seqs[0] + 1 if seqs else 0
    return {"received": len(seqs), "first_seq": seqs[0] if seqs else None, "missing": span - len(seqs),
            "in_order": all(b > a for a, b in zip(seqs, seqs[1:])), "gains": gains}


def rust_peer(args, robot):
    """examples/zenoh_peer.rs, the Rust zenoh crate in peer mode.

    zenoh 1.10.2's TLS link reads and writes one rustls connection from two tasks at once
    (eclipse-zenoh/zenoh#2557, open), which now and then corrupts it: the process aborts in
    rustls under zenoh_link_tls (seen once here, in a Rust peer through the standalone
    router). That abort, and only it, is printed and the example run once more: what is
    checked is what a clean run receives."""
    for attempt in range(2):
        r = subprocess.run([EXAMPLE, *args, robot, str(SECONDS)], capture_output=True, text=True, timeout=150)
        upstream = r.returncode == -6 and "zenoh_link_tls" in r.stderr and "rustls" in r.stderr
        if attempt == 0 and upstream:
            print(f"zenoh_peer aborted in zenoh's TLS link (eclipse-zenoh/zenoh#2557); once more:\n{r.stderr[-1500:]}")
            continue
        break
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def check(name, got):
    # The robot's state, period by period, in order: of the SECONDS of periods the client
    # waited for (the robot's clock), at least a second's worth arrived, each a newer period
    # than the one before. How many periods the window lacks is printed, not
    # asserted: `state` drops rather than stalls under congestion (docs/topics.md), and ci41
    # lost 17 through the standalone router to a host that stalled a process for longer than the queues hold.
    print(f"{name}: {got['received']} received, {got['missing']} periods missing")
    assert got["received"] >= 1000, f"{name}: {got}"
    assert got["in_order"], f"{name}: out of order: {got}"
    assert "stiffness" in got["gains"], f"{name}: cmd/gains answered {got['gains']}"


@pytest.fixture(scope="module")
def up_stack():
    """`phri up`: the server's router on loopback and a simulated bridge."""
    from test_up_and_examples import up, up_log
    with tempfile.TemporaryDirectory() as tmp:
        http, zport = free_port(), free_port()
        p = up(os.path.join(tmp, "data"), http, zport, cwd=tmp)
        try:
            try:
                wait("the robot", lambda: [r for r in get(f"http://127.0.0.1:{http}/api/robots") if r["alive"]])
            except AssertionError:
                raise AssertionError(f"no live robot; phri up said:\n{up_log(p)}")
            yield {"endpoint": f"tcp/127.0.0.1:{zport}", "profile": os.path.join(tmp, "data", "zenoh")}
        finally:
            p.send_signal(2)
            p.wait(timeout=30)


@pytest.fixture(scope="module")
def router_stack():
    """docker-compose's layout: the standalone router with the secured profile, the server and a bridge."""
    with tempfile.TemporaryDirectory() as tmp:
        zport, http = free_port(), free_port()
        profile = init_profile(tmp, zport, ["lwr"])
        router = start_router(os.path.join(profile, "router.json5"), os.path.join(tmp, "router.log"))
        procs = []
        try:
            procs.append(start(["server", "--config", server_toml(tmp, http, f"{profile}/server.json5")], tmp))
            base = f"http://127.0.0.1:{http}/api"
            wait("the server", lambda: rest("GET", f"{base}/health"))
            procs.append(start(["bridge", "--config", bridge_toml(tmp, "lwr", f"{profile}/bridge-lwr.json5")], tmp))
            try:
                wait("the robot through the standalone router", lambda: (lambda r: r["alive"] and r.get("state"))(
                    rest("GET", f"{base}/robots/lwr")))
            except AssertionError:
                raise AssertionError("no live robot through the standalone router; the router said:\n" + open(router.log_path).read())
            yield profile
        finally:
            stop(procs)
            router.terminate()
            router.wait(timeout=20)


@pytest.mark.parametrize("mode", ["client", "peer"])
def test_up_python_viewer(up_stack, mode):
    profile = up_stack["profile"]
    got = python_client(profile_conf(profile, "viewer.json5", mode), "lwr",
                        gains_conf=profile_conf(profile, "server.json5", mode))
    check(f"python {mode} with phri up's viewer identity", got)


def test_up_rust_peer(up_stack):
    got = rust_peer(["--config", os.path.join(up_stack["profile"], "server.json5"), "--peer"], "lwr")
    assert got["mode"] == "peer", got
    check("rust peer", got)


def test_up_a_session_without_an_identity_gets_nothing(up_stack):
    """Zenoh's default configuration plus the endpoint, no identity: as a client the router
    refuses it; as a peer (which opens without a router) it receives no state, its command
    and its read of the gains get no answer, and its jog does not move the arm."""
    anonymous = zenoh.Config()
    anonymous.insert_json5("connect/endpoints", json.dumps([up_stack["endpoint"]]))
    client = zenoh.Config.from_json5(json.dumps({"mode": "client", "connect": {"endpoints": [up_stack["endpoint"]]}}))
    with pytest.raises(zenoh.ZError):
        zenoh.open(client)
    # The positive control: the viewer's file receives state on the same router, now.
    viewer = zenoh.open(profile_conf(up_stack["profile"], "viewer.json5", "client"))
    try:
        seen = []
        sub = viewer.declare_subscriber("phri/lwr/state", lambda s: seen.append(json.loads(s.payload.to_bytes())))
        wait("state for the viewer", lambda: seen, 20)
        before = seen[-1]
        session = zenoh.open(anonymous)
        try:
            got = []
            session.declare_subscriber("phri/lwr/state", lambda s: got.append(1))
            gains = read_gains(session, "lwr", attempts=1, timeout=3.0)
            started = [r for r in session.get("phri/lwr/cmd/cycle", payload=json.dumps({"action": "start"}), timeout=3.0)]
            for i in range(200):
                session.put("phri/lwr/teleop", json.dumps({"seq": i + 1, "stamp_ns": time.time_ns(), "force": [30.0, 0, 0]}),
                            congestion_control=zenoh.CongestionControl.BLOCK)
            # A second of the robot's own periods after the jog, read by the viewer.
            wait("a second of the robot's periods", lambda: seen[-1]["seq"] >= before["seq"] + 1000 + 400, 60)
            after = seen[-1]
        finally:
            session.close()
        sub.undeclare()
    finally:
        viewer.close()
    assert got == [], f"{len(got)} state samples reached a session without an identity"
    assert gains == {"error": "no reply"} and started == [], (gains, started)
    # The printed operator identity may command its robot: its read of the gains answers.
    operator = zenoh.open(profile_conf(up_stack["profile"], "operator-lwr.json5", "client"))
    try:
        assert "stiffness" in read_gains(operator, "lwr"), "the operator's query of cmd/gains"
    finally:
        operator.close()
    assert after["mode"] == "idle" and max(abs(a - b) for a, b in zip(after["p"], before["p"])) < 0.002, (before, after)


def profile_conf(profile, name, mode):
    """docs/topics.md's first block's configuration with identity `name` of `profile` (the
    page's `data/zenoh/viewer.json5`), in `mode`."""
    text = open(os.path.join(ROOT, "docs", "topics.md")).read()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if b.startswith("import json, zenoh"))
    opening = block[:block.index("with zenoh.open(conf)")]
    page = 'zenoh.Config.from_file("data/zenoh/viewer.json5")'
    assert page in opening, opening
    opening = opening.replace(page, f"zenoh.Config.from_file({os.path.join(profile, name)!r})")
    if mode == "client":
        opening = opening.replace('conf.insert_json5("mode", \'"peer"\')', "pass")
    scope = {}
    exec(opening, scope)
    return scope["conf"]


@pytest.mark.router
@pytest.mark.parametrize("mode", ["client", "peer"])
def test_router_python_viewer(router_stack, mode):
    # The viewer subscribes; reading the gains is a query on the command key, which only the
    # server's identity may send (the same key with a payload changes them).
    got = python_client(profile_conf(router_stack, "viewer.json5", mode), "lwr",
                        gains_conf=profile_conf(router_stack, "server.json5", mode))
    check(f"python {mode} through the standalone router", got)
    # And the viewer's own query gets nothing: the router's access control.
    viewer = zenoh.open(profile_conf(router_stack, "viewer.json5", mode))
    try:
        assert read_gains(viewer, "lwr", attempts=1, timeout=10.0) == {"error": "no reply"}
    finally:
        viewer.close()


@pytest.mark.router
def test_router_rust_peer(router_stack):
    got = rust_peer(["--config", os.path.join(router_stack, "server.json5"), "--peer"], "lwr")
    assert got["mode"] == "peer", got
    check("rust peer through the standalone router", got)
