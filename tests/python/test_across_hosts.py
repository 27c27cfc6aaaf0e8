"""Across hosts (issue 15): three network namespaces joined by veth links, as three machines.

    robot PC (bridge)  --veth 10.231.1.0/24--  router (phri zenoh router)  --veth 10.231.2.0/24--  server

Each namespace has only its loopback and its links, with addresses of its own; nothing leaves
them, and the test removes them at the end. The standalone router runs the secured profile of `phri zenoh
init`, the bridge and the server theirs, and a viewer on the server machine
(tests/python/netns_probe.py) measures the state stream: its rate, missing periods and the
latency from the bridge's measurement (`stamp_ns`) to the viewer, on the shared clock; and a
remote operator there (examples/python/teleop.py --latency) times its teleop round trip.

Then the link between the robot PC and the router is cut for 5 s (`ip link set down`) in the
middle of a cycle. The loop goes on at its period: the cycle's recording reaches the server
complete, with every period, once; and publishing resumes by itself. The figures are printed
(`-s` shows them) and docs/deployment.md records a run; none is a pass mark.

Needs root (network namespaces); the test machines run as root.
"""
import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time

import pytest

from helpers import ROOT, free_port, router_command
from test_secure_profile import TOKEN, write_config

TAG = f"p{os.getpid() % 100000}"
NS = {"robot": f"phri-{TAG}-robot", "router": f"phri-{TAG}-router", "server": f"phri-{TAG}-server"}
ROUTER_ON_ROBOT_LINK = "10.231.1.1"
OUTAGE_S = 5.0

pytestmark = [pytest.mark.router,
              pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")]


def ip(*args):
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def in_ns(name, argv, **kw):
    return subprocess.Popen(["ip", "netns", "exec", NS[name], *argv], **kw)


def build_network():
    for ns in NS.values():
        ip("netns", "add", ns)
        ip("-n", ns, "link", "set", "lo", "up")
    # robot PC <-> router, server <-> router; the router's end of each link is .1.
    links = [("robot", "rb", "10.231.1"), ("server", "sv", "10.231.2")]
    for host, short, net in links:
        a, b = f"{short}0{TAG}"[:15], f"{short}1{TAG}"[:15]
        ip("link", "add", a, "netns", NS[host], "type", "veth", "peer", "name", b, "netns", NS["router"])
        ip("-n", NS[host], "addr", "add", f"{net}.2/24", "dev", a)
        ip("-n", NS["router"], "addr", "add", f"{net}.1/24", "dev", b)
        ip("-n", NS[host], "link", "set", a, "up")
        ip("-n", NS["router"], "link", "set", b, "up")
    # The server reaches the router at its robot-link address (the one the certificate and
    # the profiles name), which is the router's own: no forwarding.
    ip("-n", NS["server"], "route", "add", "10.231.1.0/24", "via", "10.231.2.1")
    return f"rb1{TAG}"[:15]


def remove_network():
    for ns in NS.values():
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def test_three_hosts_rate_latency_and_a_5_s_cut_of_the_robot_link():
    remove_network()
    with tempfile.TemporaryDirectory() as tmp:
        procs = []
        try:
            robot_link = build_network()
            zport, http = free_port(), free_port()
            profile = init_profile_for(tmp, zport)
            env = dict(os.environ, PHRI_TOKEN=TOKEN)
            logs = {n: open(os.path.join(tmp, f"{n}.log"), "w") for n in ("router", "server", "bridge")}
            procs.append(in_ns("router", router_command(f"{profile}/router.json5"),
                               stdout=logs["router"], stderr=subprocess.STDOUT))
            server_cfg = write_config(tmp, "server.toml", f'[http]\nlisten = "127.0.0.1:{http}"\n'
                                      f'[storage]\ndata_dir = "{tmp}/data"\n'
                                      f'[zenoh]\nconfig_file = "{profile}/server.json5"\n')
            procs.append(in_ns("server", [os.environ["PHRI"], "server", "--config", server_cfg], env=env,
                               stdout=subprocess.DEVNULL, stderr=logs["server"], cwd=tmp))
            os.makedirs(f"{tmp}/robot-pc")
            bridge_cfg = write_config(tmp, "robot-pc/bridge.toml",
                                      'robot = "lwr"\nbackend = "sim"\n[realtime]\npriority = 0\nlock_memory = false\n'
                                      f'[zenoh]\nconfig_file = "{profile}/bridge-lwr.json5"\n')
            procs.append(in_ns("robot", [os.environ["PHRI"], "bridge", "--config", bridge_cfg],
                               stdout=subprocess.DEVNULL, stderr=logs["bridge"], cwd=f"{tmp}/robot-pc"))
            probe = in_ns("server", [sys.executable, os.path.join(ROOT, "tests/python/netns_probe.py"), str(http),
                                     TOKEN, f"{profile}/viewer.json5", "lwr", "5000"],
                          stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
            procs.append(probe)

            def ask(word):
                probe.stdin.write(word + "\n")
                probe.stdin.flush()

            lines = queue.Queue()
            threading.Thread(target=lambda: [lines.put(l) for l in probe.stdout] + [lines.put("")],
                             daemon=True).start()

            def answer(event, limit=180):
                try:
                    line = lines.get(timeout=limit)
                except queue.Empty:
                    line = ""
                logs_text = "".join(f"== {n}\n" + open(os.path.join(tmp, f"{n}.log")).read()[-2000:] for n in logs)
                assert line, f"the probe said nothing more (waiting for {event}):\n{logs_text}"
                got = json.loads(line)
                assert got.get("event") == event, f"{got}\n{logs_text}"
                return got

            answer("ready")
            ask("steady")
            steady = answer("steady")
            # A remote operator on the server machine (the secured profile's operator
            # identity): the teleop round trip across the namespaces, for docs/teleop.md.
            lat = subprocess.run(["ip", "netns", "exec", NS["server"], sys.executable,
                                  os.path.join(ROOT, "examples/python/teleop.py"), "--config",
                                  f"{profile}/operator-lwr.json5", "--robot", "lwr", "--latency", "40"],
                                 capture_output=True, text=True, timeout=120)
            assert lat.returncode == 0 and lat.stdout.count("(40 steps)") == 2, lat.stdout + lat.stderr
            ask("start")
            answer("started")
            ip("-n", NS["router"], "link", "set", robot_link, "down")
            ask("cut")
            time.sleep(OUTAGE_S)  # the outage itself (the scenario, not a wait for something)
            ip("-n", NS["router"], "link", "set", robot_link, "up")
            ask("restored")
            outage = answer("outage")
            ask("quit")

            print(f"\nacross three namespaces: {json.dumps(steady)}\n5 s cut of the robot link: {json.dumps(outage)}")
            print(f"a remote operator on the server machine:\n{lat.stdout}")
            # Every state that arrives is a newer one; how many a stalled host's queues dropped
            # on the way is a figure (printed above), not a verdict.
            assert steady["in_order"] and steady["samples"] == 5000, steady
            run = outage["run"]
            # The loop went on: the cycle's recording is complete, every period, and it is
            # stored once.
            assert outage["runs"] == 1, outage
            assert run["complete"] and run["gaps"] == 0 and run["dropped"] == 0, run
            assert run["samples"] > 3900, run  # a 4 s movement at 1 kHz
            # Nothing crossed the cut link while it was down, and publishing resumed.
            assert outage["first_seq_after"] > outage["last_seq_before"], outage
        finally:
            for p in reversed(procs):
                if p.poll() is None:
                    p.terminate()
                    try:
                        p.wait(timeout=20)
                    except subprocess.TimeoutExpired:
                        p.kill()
            remove_network()
    assert not [n for n in subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout.split()
                if n.startswith(f"phri-{TAG}")], "the namespaces are removed"


def init_profile_for(tmp, port):
    """The secured profile with the router at its robot-link address."""
    profile = os.path.join(tmp, "profile")
    out = subprocess.run([os.environ["PHRI"], "zenoh", "init", profile, "--port", str(port), "--robot", "lwr",
                          "--host", ROUTER_ON_ROBOT_LINK, "--listen", "0.0.0.0"],
                         check=True, capture_output=True, text=True).stdout
    assert "router.json5" in out, out
    return profile
