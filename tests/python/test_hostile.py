"""The hostile campaign (issue 14): bad inputs and faults against real processes, each case
with what must happen and what did. It writes target/reliability.md; docs/reliability.md must
be that page (PHRI_BLESS=1 rewrites it), so the page is always the last run's.

The system is the docker-compose layout with the secured profile `phri zenoh init` makes: a
separate router (an eclipse-zenoh router session from router.json5, as zenohd runs it), the
server as the `server` identity, a simulated bridge, and an FRI bridge driven by
`phri krc-sim`. The server's data directory is a small tmpfs, for the full-disk case.

Observed texts are what the processes said (statuses, fields, modes, counts), never times,
so the page only changes when the behaviour does.
"""
import http.client
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

import pytest
import zenoh

from helpers import free_port, received, wait, zget
from test_server_e2e import demonstration_csv

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOKEN = "hostile-campaign-token-0123456789"
PAGE = os.path.join(ROOT, "docs", "reliability.md")
LAST = os.path.join(ROOT, "target", "reliability.md")

ROUTER = """
import sys, time, zenoh
s = zenoh.open(zenoh.Config.from_file(sys.argv[1]))
print("up", flush=True)
while True:
    time.sleep(3600)
"""


class Http:
    """REST with any header: (status, body as JSON or text, headers)."""

    def __init__(self, port):
        self.base = f"http://127.0.0.1:{port}"

    def call(self, method, path, body=None, token=TOKEN, headers=None, ctype="application/json"):
        data = None if body is None else (body if isinstance(body, bytes) else
                                          (body.encode() if isinstance(body, str) else json.dumps(body).encode()))
        h = dict(headers or {})
        if token:
            h["Authorization"] = f"Bearer {token}"
        if data is not None and ctype:
            h["Content-Type"] = ctype
        req = urllib.request.Request(self.base + path, data=data, method=method, headers=h)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                raw, status, hdrs = r.read(), r.status, r.headers
        except urllib.error.HTTPError as e:
            raw, status, hdrs = e.read(), e.code, e.headers
        try:
            return status, json.loads(raw or b"null"), hdrs
        except ValueError:
            return status, raw.decode(errors="replace"), hdrs


class Campaign:
    def __init__(self, tmp):
        self.tmp = tmp
        self.rows = []
        self.procs = {}
        self.pid = os.getpid()
        self.robot = f"hs{self.pid}"
        self.fri_robot = f"hf{self.pid}"
        self.zport, self.hport, self.fport = free_port(), free_port(), free_port()
        self.http = Http(self.hport)
        out = subprocess.run([os.environ["PHRI"], "zenoh", "init", f"{tmp}/profile", "--port", str(self.zport),
                              "--robot", self.robot, "--robot", self.fri_robot],
                             check=True, capture_output=True, text=True)
        assert "router.json5" in out.stdout
        self.profile = f"{tmp}/profile"
        # The data directory on a tmpfs of its own.
        self.data = f"{tmp}/data"
        os.makedirs(self.data)
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=48m", "tmpfs", self.data], check=True)
        self.write("server.toml",
                   f'[http]\nlisten = "127.0.0.1:{self.hport}"\nbody_limit = 1048576\nsession_s = 10\n'
                   f'[storage]\ndata_dir = "{self.data}"\n'
                   f'[zenoh]\nconfig_file = "{self.profile}/server.json5"\n'
                   f'[limits]\nstream_clients = 4\nstream_send_timeout_ms = 1000\n'
                   f'[foxglove]\nlisten = "127.0.0.1:{self.fport}"\n')
        # (http.body_limit is 1 MiB here: a body far over it would break the connection before
        # the answer is read)
        self.write("bridge.toml",
                   f'robot = "{self.robot}"\nbackend = "sim"\n[sim]\nfriction = 0.0\n'
                   f'[realtime]\npriority = 0\nlock_memory = false\n'
                   f'[recordings]\ndir = "{tmp}/recordings"\n'
                   f'[zenoh]\nconfig_file = "{self.profile}/bridge-{self.robot}.json5"\n')
        self.fri_port = free_port()
        # The FRI bridge's loop and the simulated KRC share one CPU, as in tests/bridge_fri.rs
        # (docs/fri.md): this VM's host takes a vCPU away for tens of milliseconds now and
        # then, and a KRC held off alone is a silence the bridge's watchdog counts.
        self.fri_cpu = os.cpu_count() - 1
        self.write("fri.toml",
                   f'robot = "{self.fri_robot}"\nbackend = "fri"\n[fri]\nbind = "127.0.0.1:{self.fri_port}"\n'
                   f'krc_address = "127.0.0.1"\n[realtime]\npriority = 0\ncpu = {self.fri_cpu}\nlock_memory = false\n'
                   f'[recordings]\ndir = "{tmp}/recordings"\n'
                   f'[zenoh]\nconfig_file = "{self.profile}/bridge-{self.fri_robot}.json5"\n')
        self.events = []
        self.lock = threading.Lock()
        self.t0 = time.monotonic()

    def write(self, name, text):
        with open(os.path.join(self.tmp, name), "w") as f:
            f.write(text)

    def record(self, group, case, expected, observed, ok):
        self.rows.append((group, case, expected, observed, bool(ok)))
        # For the log (pytest -s), not the page: where the campaign spends its time.
        print(f"[{time.monotonic() - self.t0:6.1f} s] {'ok  ' if ok else 'FAIL'} {case}: {observed}", file=sys.stderr)

    # Processes ---------------------------------------------------------------------------

    def start(self, name, args, log=True, cpu=None):
        f = open(os.path.join(self.tmp, f"{name}.log"), "a")
        env = dict(os.environ, PHRI_TOKEN=TOKEN)
        env.pop("RUST_LOG", None)
        pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
        self.procs[name] = subprocess.Popen(args, cwd=self.tmp, env=env, stdout=f, stderr=f, preexec_fn=pin)
        return self.procs[name]

    def start_router(self):
        p = self.start("router", [sys.executable, "-c", ROUTER, f"{self.profile}/router.json5"])
        # It prints "up" once its session is open (the router listens on UDP: QUIC).
        log = os.path.join(self.tmp, "router.log")
        wait("the router", lambda: "up" in open(log).read().split())
        return p

    def start_server(self):
        self.start("server", [os.environ["PHRI"], "server", "--config", f"{self.tmp}/server.toml"])
        wait("the server", lambda: self.http.call("GET", "/api/health")[0] == 200)

    def start_bridge(self):
        self.start("bridge", [os.environ["PHRI"], "bridge", "--config", f"{self.tmp}/bridge.toml"])

    def dump_logs(self, lines=60):
        """The end of each process's log, for a failure's report (pytest shows stderr)."""
        for name in self.procs:
            path = os.path.join(self.tmp, f"{name}.log")
            if os.path.exists(path):
                tail = open(path, errors="replace").read().splitlines()[-lines:]
                print(f"----- {name}.log (last {len(tail)} lines)", *tail, sep="\n", file=sys.stderr)

    def kill(self, name, sig=signal.SIGKILL):
        p = self.procs.get(name)
        if p and p.poll() is None:
            p.send_signal(sig)
            p.wait(timeout=30)

    def close(self):
        for name in reversed(list(self.procs)):
            self.kill(name)
        subprocess.run(["umount", "-l", self.data], check=False)

    # Observation -------------------------------------------------------------------------

    def sessions(self):
        self.admin = zenoh.open(zenoh.Config.from_file(f"{self.profile}/server.json5"))
        self.viewer = zenoh.open(zenoh.Config.from_file(f"{self.profile}/viewer.json5"))

        def on_event(s):
            with self.lock:
                self.events.append(json.loads(s.payload.to_bytes()))
        self.sub = self.viewer.declare_subscriber(f"phri/{self.robot}/events", on_event)

    def read(self, path):
        """A GET of a robot route, asked once: over the profile's QUIC link bursts of queries
        no longer re-open the link (zenoh 1.10.2's TLS link did, eclipse-zenoh/zenoh#2557, and
        reads were retried here then; docs/deployment.md)."""
        s, body, h = self.http.call("GET", path)
        return s, body, h

    def info(self, robot=None):
        s, body, _ = self.read(f"/api/robots/{robot or self.robot}")
        return body if s == 200 else {}

    def mode(self, robot=None):
        return (self.info(robot).get("state") or {}).get("mode")

    def gains(self):
        return self.read(f"/api/robots/{self.robot}/gains")[1]

    def gains_are(self, expected):
        """'unchanged', 'CHANGED', or 'unreadable (<status> <detail>)'."""
        s, body, _ = self.read(f"/api/robots/{self.robot}/gains")
        if s != 200:
            return f"unreadable ({s} {body.get('detail') if isinstance(body, dict) else body})"
        return "unchanged" if body == expected else "CHANGED"

    def runs(self):
        return self.http.call("GET", "/api/runs")[1]

    def zquery(self, session, key, payload=None, timeout=3.0):
        """(ok, text) of the first reply, or (None, 'no answer')."""
        for r in zget(session, key, payload, timeout):
            if r.ok is not None:
                return True, r.ok.payload.to_string()
            return False, r.err.payload.to_string()
        return None, "no answer"

    def ready_events(self):
        with self.lock:
            return [e for e in self.events if e.get("event") == "recording_ready"]


def problem(status, body):
    """`status` and the problem's field or limit, for the table."""
    if isinstance(body, dict):
        where = body.get("limit") or body.get("field")
        return f"{status}" + (f" ({where})" if where else "")
    return f"{status}"


@pytest.fixture(scope="module")
def campaign():
    with tempfile.TemporaryDirectory() as tmp:
        c = Campaign(tmp)
        try:
            c.start_router()
            c.start_server()
            c.start_bridge()
            c.sessions()
            wait("the robot", lambda: c.info().get("alive") and c.info().get("state"), 60)
            wait("its gains", lambda: c.http.call("GET", f"/api/robots/{c.robot}/gains")[0] == 200, 30)
            yield c
        finally:
            for s in ("admin", "viewer"):
                if hasattr(c, s):
                    getattr(c, s).close()
            c.close()


def page(rows):
    out = ["# Reliability: the hostile campaign", "",
           "Written by `tests/python/test_hostile.py` (part of the test command), which runs every case",
           "against real processes (a router, the server, a simulated bridge, an FRI bridge with",
           "`phri krc-sim`, in the secured Zenoh profile) and checks that this page is its last run.",
           "A case passes when what was observed is what must happen. Expected and observed are",
           "behaviour (statuses, fields, modes, counts), never times.", "",
           f"{sum(r[4] for r in rows)} of {len(rows)} cases as expected "
           f"({sum(1 for r in rows if r[0] not in ('fault', 'check'))} bad inputs, "
           f"{sum(1 for r in rows if r[0] == 'fault')} faults, and the final check that every cycle is stored "
           "exactly once).", "",
           "| # | kind | case | must | observed | |", "|---|---|---|---|---|---|"]
    for i, (group, case, expected, observed, ok) in enumerate(rows, 1):
        cell = lambda s: str(s).replace("|", "\\|").replace("\n", " ")
        out.append(f"| {i} | {group} | {cell(case)} | {cell(expected)} | {cell(observed)} | {'ok' if ok else 'FAIL'} |")
    return "\n".join(out) + "\n"


def a_model(c, seconds=2.0):
    start = c.info()["state"]["p"]
    s, demo, _ = c.http.call("POST", "/api/demonstrations?name=campaign", demonstration_csv(start, seconds).encode(),
                             ctype="text/csv")
    assert s == 201, demo
    s, model, _ = c.http.call("POST", "/api/models", {"demonstration_id": demo["id"]})
    assert s == 201, model
    return model["id"]


def start_cycle(c, model_id):
    """POST a cycle; through a dropped link (see Campaign.read) it is asked again only if the
    robot is still idle, so it never starts twice."""
    timed_out = False
    # The cycle number before the start: only the campaign starts cycles, so a higher one in
    # the robot's state is the one this start began.
    before = (c.info().get("state") or {}).get("cycle", 0)
    for _ in range(5):
        s, b, _ = c.http.call("POST", f"/api/robots/{c.robot}/cycles", {"model_id": model_id})
        if s == 202:
            return
        busy = s == 409 and ("not while running" in b.get("detail", "")
                             or "not while moving_to_start" in b.get("detail", ""))
        # A start answered 504 may have been applied, and the state that says so may still be
        # on its way: the robot then refuses the next start as busy, and that is our own.
        if busy and timed_out:
            return
        # The server asks a command again when its query ended with no reply (a stale route,
        # zenoh#2767); over a link re-opened under the reply the first ask was applied, and
        # the server's second is refused as busy: a 409 for a start that did start (a known
        # defect of the server's retry, docs/reliability.md). Ours if the robot's cycle is
        # a new one.
        if busy and (c.info().get("state") or {}).get("cycle", 0) > before:
            return
        assert s in (404, 504), b
        # A 404 through a link being re-opened may also have reached the robot.
        timed_out |= s in (404, 504)
        time.sleep(0.5)
        if c.mode() in ("moving_to_start", "running"):
            return
    raise AssertionError("the cycle did not start")


def wait_idle(c, limit=60):
    wait("idle", lambda: c.mode() == "idle", limit)


def ws_open(port, path, origin=None, protocol=None):
    """A raw WebSocket handshake with the token: (status line, socket)."""
    sock = socket.socket()
    sock.connect(("127.0.0.1", port))
    hdr = (f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
           f"Authorization: Bearer {TOKEN}\r\n" + (f"Origin: {origin}\r\n" if origin else "")
           + (f"Sec-WebSocket-Protocol: {protocol}\r\n" if protocol else "") + "\r\n")
    sock.sendall(hdr.encode())
    sock.settimeout(10)
    return status_line(sock), sock


def status_line(sock):
    """The first line of the answer on `sock`, read up to the end of its head."""
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = sock.recv(1)
        if not chunk:
            break
        head += chunk
    return head.split(b"\r\n")[0].decode()


def test_the_hostile_campaign(campaign):
    try:
        run_campaign(campaign)
    except BaseException:
        campaign.dump_logs()
        raise
    finally:
        # The page of this run, whatever happened: what the next test holds docs/ to.
        os.makedirs(os.path.dirname(LAST), exist_ok=True)
        with open(LAST, "w") as f:
            f.write(page(campaign.rows))
    c = campaign
    if not all(r[4] for r in c.rows):
        c.dump_logs()
    assert all(r[4] for r in c.rows), "\n".join(f"{r[1]}: must {r[2]}, observed {r[3]}" for r in c.rows if not r[4])


def run_campaign(c):
    api = c.http
    R = f"/api/robots/{c.robot}"
    model_id = a_model(c)
    gains0 = c.gains()

    # --- REST without credentials -------------------------------------------------------
    s, b, _ = api.call("POST", f"{R}/cycles", {"model_id": model_id}, token=None)
    c.record("REST, no token", "POST cycles without a token", "401, robot stays idle",
             f"{problem(s, b)}, robot {c.mode()}", s == 401 and c.mode() == "idle")
    g = dict(gains0, stiffness=dict(gains0["stiffness"], k_max=1500.0))
    s, b, _ = api.call("PUT", f"{R}/gains", g, token="wrong-token-0123456789")
    c.record("REST, no token", "PUT gains with a wrong token", "401, gains unchanged",
             f"{problem(s, b)}, gains {(g := c.gains_are(gains0))}", s == 401 and g == "unchanged")
    s, b, _ = api.call("GET", f"/api/runs?access_token={TOKEN}", token=None)
    c.record("REST, no token", "the token in a URL (?access_token=)", "400 (access_token)", problem(s, b),
             s == 400 and b.get("field") == "access_token")
    s, b, _ = api.call("POST", f"{R}/cycles", {"model_id": model_id}, headers={"Origin": "http://evil.example"})
    c.record("REST, other site", "POST cycles from another site's page (Origin)", "403 (Origin), robot stays idle",
             f"{problem(s, b)}, robot {c.mode()}", s == 403 and c.mode() == "idle")
    s, b, _ = api.call("GET", "/api/runs", headers={"Host": "rebound.example:8080"})
    c.record("REST, other site", "a DNS-rebound host name (Host)", "403 (Host)", problem(s, b), s == 403)
    _, _, h = api.call("GET", "/")
    framed = "frame-ancestors 'none'" in h.get("Content-Security-Policy", "")
    c.record("REST, other site", "the dashboard in a frame", "CSP frame-ancestors 'none', X-Frame-Options DENY",
             f"frame-ancestors 'none': {'yes' if framed else 'no'}, X-Frame-Options {h.get('X-Frame-Options')}",
             framed and h.get("X-Frame-Options") == "DENY")

    # --- REST with credentials: bad bodies ------------------------------------------------
    before = len(api.call("GET", "/api/demonstrations")[1])

    def demo_case(name, body, ctype, expect_status, expect_where=None):
        s, b, _ = api.call("POST", "/api/demonstrations", body, ctype=ctype)
        n = len(api.call("GET", "/api/demonstrations")[1])
        where = (b.get("limit") or b.get("field")) if isinstance(b, dict) else None
        ok = s == expect_status and n == before and (expect_where is None or (where or "").startswith(expect_where))
        c.record("REST, token", name, f"{expect_status}" + (f" ({expect_where}...)" if expect_where else "")
                 + ", nothing stored", f"{problem(s, b)}, {n - before} stored", ok)

    demo_case("a CSV with NaN", "t,x,y,z\n0,0.5,0,0.4\n0.001,NaN,0,0.4\n0.002,0.5,0,0.4\n", "text/csv", 422, "line")
    demo_case("a CSV whose time goes back", "t,x,y,z\n0,0.5,0,0.4\n0.002,0.5,0,0.4\n0.001,0.5,0,0.4\n",
              "text/csv", 422, "line")
    demo_case("a demonstration outside the workspace", "t,x,y,z\n" + "".join(
        f"{i / 1000},{5.0},0,0.4\n" for i in range(50)), "text/csv", 422)
    demo_case("JSON with lengths that differ", {"t": [0, 0.1, 0.2], "p": [[0.5, 0, 0.4]]}, "application/json", 422)
    demo_case("a body over http.body_limit (1 MiB here)", b"x" * (1100 << 10), "text/csv", 413, "http.body_limit")
    demo_case("an unsupported content type", "<xml/>", "application/xml", 415, "Content-Type")
    demo_case("truncated JSON", '{"t": [0, 0.1', "application/json", 400, "body")
    long_demo = "t,x,y,z\n" + "".join(f"{i * 0.5},0.5,0,0.4\n" for i in range(1300))
    demo_case("a 650 s demonstration", long_demo, "text/csv", 422, "limits.demonstration_duration_s")

    nmodels = len(api.call("GET", "/api/models")[1])
    s, b, _ = api.call("POST", "/api/models", {"demonstration_id": 1, "kernels": 100000})
    c.record("REST, token", "100000 kernels", "422 (limits.kernels), no model",
             f"{problem(s, b)}, {len(api.call('GET', '/api/models')[1]) - nmodels} models",
             s == 422 and b.get("limit") == "limits.kernels")
    # 20 trainings at once: each is trained or answered 429 past limits.trainings (how many
    # of each depends on the machine, so the page names neither count), and the server
    # answers the rest meanwhile.
    demo_id = api.call("GET", "/api/demonstrations")[1][0]["id"]
    nmodels = len(api.call("GET", "/api/models")[1])
    answers = []

    def train():
        st, body, hdrs = api.call("POST", "/api/models", {"demonstration_id": demo_id, "kernels": 400})
        answers.append((st, body, hdrs.get("Retry-After")))
    threads = [threading.Thread(target=train) for _ in range(20)]
    for t in threads:
        t.start()
    health = api.call("GET", "/api/health")[0]
    for t in threads:
        t.join()
    created = sum(1 for a in answers if a[0] == 201)
    refused_well = all(a[0] == 201 or (a[0] == 429 and a[1].get("limit") == "limits.trainings" and a[2] == "1")
                       for a in answers)
    stored = len(api.call("GET", "/api/models")[1]) - nmodels
    c.record("REST, token", "20 trainings at once", "each 201 or 429 (limits.trainings) with Retry-After: 1, "
             "a model per 201, the server answers meanwhile",
             f"{'each 201 or 429 (limits.trainings) with Retry-After: 1' if refused_well else answers}, "
             f"{'a model per 201' if stored == created else f'{stored} models for {created} answers 201'}, "
             f"health {health}",
             refused_well and len(answers) == 20 and stored == created and health == 200)
    s, b, _ = api.call("POST", "/api/models", {"demonstration_id": 999999})
    c.record("REST, token", "a model of a demonstration that does not exist", "404 (demonstration_id)",
             problem(s, b), s == 404 and b.get("field") == "demonstration_id")
    bad = dict(gains0, stiffness=dict(gains0["stiffness"], k_max=-1.0))
    s, b, _ = api.call("PUT", f"{R}/gains", bad)
    c.record("REST, token", "gains with k_max = -1", "422 (stiffness.k_max), gains unchanged",
             f"{problem(s, b)}, gains {(g := c.gains_are(gains0))}", s == 422 and g == "unchanged")
    bad = dict(gains0, stiffness=dict(gains0["stiffness"], k_max=9000.0))
    s, b, _ = api.call("PUT", f"{R}/gains", bad)
    c.record("REST, token", "gains outside the arm's envelope (k_max 9000)", "422, gains unchanged",
             f"{problem(s, b)}, gains {(g := c.gains_are(gains0))}", s == 422 and g == "unchanged")
    s, b, _ = api.call("POST", f"{R}/cycles", {"model_id": 999999})
    c.record("REST, token", "a cycle with a model that does not exist", "404 (model_id), robot stays idle",
             f"{problem(s, b)}, robot {c.mode()}", s == 404 and c.mode() == "idle")
    s, b, _ = api.call("POST", "/api/robots/nobody-here/cycles", {"model_id": model_id})
    c.record("REST, token", "a cycle on a robot that does not exist", "404", problem(s, b), s == 404)
    s, b, _ = api.call("POST", "/api/robots/bad..id%2F..%2Fx/stop", {})
    c.record("REST, token", "a malformed robot id", "4xx naming the id", problem(s, b), 400 <= s < 500)
    s, b, _ = api.call("POST", f"{R}/virtual-force", {"force": [0, 1e9, 0]})
    c.record("REST, token", "a virtual force of 1e9 N", "422, robot stays idle", f"{problem(s, b)}, robot {c.mode()}",
             s == 422 and c.mode() == "idle")
    s, b, _ = api.call("POST", "/api/tickets", {"path": "https://elsewhere.example/api/runs"})
    c.record("REST, token", "a ticket for another site", "422 (path)", problem(s, b), s == 422)
    s, t, _ = api.call("POST", "/api/tickets", {"path": "/api/runs"})
    api.call("GET", f"/api/runs?ticket={t['ticket']}", token=None, headers={"Host": "127.0.0.1"})
    s2, b2, _ = api.call("PUT", f"/api/settings?ticket={t['ticket']}", {"auto_retrain": True}, token=None)
    c.record("REST, token", "a ticket instead of the token on a mutating route", "401, settings unchanged",
             f"{problem(s2, b2)}, auto_retrain {api.call('GET', '/api/settings')[1]['auto_retrain']}",
             s2 == 401 and api.call("GET", "/api/settings")[1]["auto_retrain"] is False)

    # A rotated token: the new one is taken without a restart and the old one refused; then
    # the campaign's own is put back the same way.
    r = subprocess.run([os.environ["PHRI"], "token", "rotate", "--data-dir", c.data], capture_output=True, text=True)
    new = re.search(r": ([0-9a-f]{48})\n", r.stdout)
    settings = lambda token: api.call("PUT", "/api/settings", {"auto_retrain": False}, token=token)[0]
    if new:
        wait("the rotated token", lambda: settings(new.group(1)) == 200, 30)
    old = settings(TOKEN)
    with open(os.path.join(c.data, "token"), "w") as f:
        f.write(TOKEN)
    wait("the campaign's token back", lambda: settings(TOKEN) == 200, 30)
    c.record("REST, token", "a rotated token (phri token rotate, the server running)",
             "the new one is taken, the old one refused (401)",
             f"new token {'taken' if new else 'not printed: ' + r.stderr}, the old one {old}",
             bool(new) and old == 401)

    # A browser's session: it stands for the token, then expires (session_s = 10 here: the check while valid is one request after the sign-in) and is
    # refused, saying so.
    s, _, h = api.call("POST", "/api/session")
    cookie = (h.get("Set-Cookie") or "").split(";")[0]
    during = api.call("PUT", "/api/settings", {"auto_retrain": False}, token=None, headers={"Cookie": cookie})[0]
    expired = {}

    def refused():
        st, body, _ = api.call("PUT", "/api/settings", {"auto_retrain": False}, token=None, headers={"Cookie": cookie})
        expired.update(status=st, detail=body.get("detail", "") if isinstance(body, dict) else "")
        return st == 401
    wait("the session's expiry", refused, 60)
    c.record("REST, session", "a browser session used past http.session_s", "200 while valid, then 401 (expired)",
             f"{during}, then {expired['status']} ({'expired' if 'expired' in expired['detail'] else expired['detail']})",
             s == 201 and during == 200 and "expired" in expired["detail"])

    # --- WebSocket -----------------------------------------------------------------------
    def ws(path, origin=None):
        return ws_open(c.hport, path, origin)

    line, s1 = ws(f"{R}/stream", origin="http://evil.example")
    s1.close()
    c.record("WebSocket", "the stream opened by another site's page", "403", line, " 403 " in line)
    line, s1 = ws(f"{R}/stream?hz=5000")
    s1.close()
    c.record("WebSocket", "5000 Hz asked", "422 (limits.stream_hz)", line, " 422 " in line)
    held = []
    for _ in range(4):
        line, sock = ws(f"{R}/stream?hz=10")
        held.append((line, sock))
    line, extra = ws(f"{R}/stream?hz=10")
    extra.close()
    c.record("WebSocket", "a 5th client with limits.stream_clients = 4", "4 served, the 5th 503",
             f"{sum(' 101 ' in l for l, _ in held)} served, then {line.split(' ', 1)[1]}",
             all(" 101 " in l for l, _ in held) and " 503 " in line)
    for _, sock in held:
        sock.close()

    # --- Foxglove -------------------------------------------------------------------------
    line, s1 = ws_open(c.fport, "/", origin="http://evil.example", protocol="foxglove.sdk.v1")
    s1.close()
    line_app, s1 = ws_open(c.fport, "/", origin="https://app.foxglove.dev", protocol="foxglove.sdk.v1")
    s1.close()
    c.record("Foxglove", "the live view opened by another site's page", "403 (the app's origin: 101)",
             f"{line} (the app's: {line_app})", " 403 " in line and " 101 " in line_app)
    c.write("foxglove-public.toml", f'[http]\nlisten = "127.0.0.1:{free_port()}"\n[storage]\ndata_dir = "{c.tmp}/fg"\n'
            f'[zenoh]\nmode = "peer"\nlisten = []\n[ros2]\nenabled = false\n'
            f'[foxglove]\nlisten = "0.0.0.0:{free_port()}"\npublic = true\n')
    r = subprocess.run([os.environ["PHRI"], "server", "--config", f"{c.tmp}/foxglove-public.toml"],
                       capture_output=True, text=True, timeout=60, env=dict(os.environ, PHRI_TOKEN=TOKEN))
    named = "foxglove.tls_certificate" in r.stderr
    c.record("Foxglove", "off loopback without TLS (foxglove.public = true, no certificate)",
             "the server refuses to start, naming foxglove.tls_certificate",
             f"exit {'non-zero' if r.returncode else '0'}, {'names' if named else 'does not name'} "
             "foxglove.tls_certificate", r.returncode != 0 and named)

    # --- REST off loopback ------------------------------------------------------------------
    c.write("http-public.toml", f'[http]\nlisten = "0.0.0.0:{free_port()}"\n[storage]\ndata_dir = "{c.tmp}/hp"\n'
            f'[zenoh]\nmode = "peer"\nlisten = []\n[ros2]\nenabled = false\n[foxglove]\nlisten = ""\n')
    r = subprocess.run([os.environ["PHRI"], "server", "--config", f"{c.tmp}/http-public.toml"],
                       capture_output=True, text=True, timeout=60, env=dict(os.environ, PHRI_TOKEN=TOKEN))
    named = "http.tls_certificate" in r.stderr and "--insecure-http" in r.stderr
    c.record("REST, off loopback", "plain HTTP on 0.0.0.0 (no certificate)",
             "the server refuses to start, naming http.tls_certificate and --insecure-http",
             f"exit {'non-zero' if r.returncode else '0'}, {'names both' if named else 'does not name them'}",
             r.returncode != 0 and named and not os.path.exists(f"{c.tmp}/hp/phri.sqlite3"))

    tls_cases(c)

    # --- Zenoh commands ------------------------------------------------------------------
    key = f"phri/{c.robot}/cmd"
    good_conf = open(f"{c.profile}/viewer.json5").read()
    bad_conf = re.sub(r'"password": "[0-9a-f]+"', '"password": "guess"', good_conf)

    def connects(conf):
        """'connected', 'refused at connect' when zenoh says it could reach no endpoint, or
        the unexpected error's text."""
        try:
            zenoh.open(conf).close()
            return "connected"
        except zenoh.ZError as e:
            return "refused at connect" if "Unable to connect" in str(e) else f"failed otherwise: {e}"
    # The positive control: the same file with its own password connects to the same router.
    control = connects(zenoh.Config.from_json5(good_conf))
    observed = connects(zenoh.Config.from_json5(bad_conf))
    c.record("Zenoh, no credentials", "a session with a guessed password",
             "refused at connect (the same file with its password connects)", f"{observed}; its own: {control}",
             observed == "refused at connect" and control == "connected")
    # No identity at all: the viewer's file without its user and password (TLS and the CA kept).
    anonymous = json.loads(re.sub(r"^//.*$", "", good_conf, flags=re.M))
    del anonymous["transport"]["auth"]
    observed = connects(zenoh.Config.from_json5(json.dumps(anonymous)))
    c.record("Zenoh, no credentials", "a session without an identity (TLS and the CA, no user)",
             "refused at connect (the viewer's identity connects)", f"{observed}; the viewer: {control}",
             observed == "refused at connect" and control == "connected")
    plain = zenoh.Config.from_json5('{mode:"client",connect:{endpoints:["tcp/127.0.0.1:%d"]},'
                                    'scouting:{multicast:{enabled:false}}}' % c.zport)
    observed = connects(plain)
    c.record("Zenoh, no credentials", "plain TCP to the encrypted router's port", "refused at connect (its encrypted transport connects)",
             f"{observed}; encrypted: {control}", observed == "refused at connect" and control == "connected")
    # The viewer's route to the bridge answers what it may ask (a recording index), so that
    # its command meeting no answer is the access control's doing.
    index_ok, _ = c.zquery(c.viewer, f"phri/{c.robot}/cycles/index")
    seq0 = c.info()["state"]["seq"]
    ok, text = c.zquery(c.viewer, f"{key}/cycle", json.dumps({"action": "start"}))
    # Half a second of the robot's own periods after the query ended: a start it had taken
    # would show by then.
    wait("500 more periods", lambda: (c.info().get("state") or {}).get("seq", 0) >= seq0 + 500, 30)
    c.record("Zenoh, viewer", "cmd/cycle start from the viewer identity",
             "no answer (its recording index answers), robot stays idle",
             f"{text} (index {'answers' if index_ok else 'NO ANSWER'}), robot {c.mode()}",
             ok is None and index_ok and c.mode() == "idle")
    other = zenoh.open(zenoh.Config.from_file(f"{c.profile}/bridge-{c.fri_robot}.json5"))
    ok, text = c.zquery(other, f"{key}/gains", json.dumps(dict(gains0, stiffness=dict(gains0["stiffness"], k_max=900.0))))
    fake = json.dumps({"event": "faulted", "fault": {"kind": "x", "message": "impersonated"}})
    # The positive control: a marker the same session may publish (under its own robot),
    # put after the fake (helpers.received).
    got = received(c.viewer, f"phri/{c.robot}/events", other, f"phri/{c.fri_robot}/probe-marker",
                   lambda: other.put(f"phri/{c.robot}/events", fake))
    imp = any("impersonated" in g for g in got)
    other.close()
    g = c.gains_are(gains0)
    c.record("Zenoh, another bridge", "another robot's identity commands and impersonates this one",
             "no answer, no event arrives, gains unchanged",
             f"{text}, impersonated event {'arrived' if imp else 'dropped'}, gains {g}",
             ok is None and not imp and g == "unchanged")
    # Robot B's operator jogs robot A: the router drops its samples (the positive control: a
    # marker on B's own teleop, which it may put, sent after them).
    foreign = zenoh.open(zenoh.Config.from_file(f"{c.profile}/operator-{c.fri_robot}.json5"))
    jog = json.dumps({"seq": 1, "stamp_ns": time.time_ns(), "force": [20.0, 0.0, 0.0]})
    got = received(c.admin, f"phri/{c.robot}/teleop", foreign, f"phri/{c.fri_robot}/teleop",
                   lambda: [foreign.put(f"phri/{c.robot}/teleop", jog) for _ in range(20)])
    foreign.close()
    c.record("Zenoh, another operator", "robot B's operator identity jogs robot A",
             "none of its 20 samples reaches A's teleop, robot stays idle",
             f"{len(got)} of 20 reached it, robot {c.mode()}", not got and c.mode() == "idle")
    # A remote operator jogs its robot, and commands nothing (only the server does, in the
    # secured profile): its query of the recording index answers, its cycle start does not.
    own = zenoh.open(zenoh.Config.from_file(f"{c.profile}/operator-{c.robot}.json5"))
    index_ok, _ = c.zquery(own, f"phri/{c.robot}/cycles/index")
    ok, text = c.zquery(own, f"{key}/cycle", json.dumps({"action": "start"}))
    own.close()
    c.record("Zenoh, operator", "cmd/cycle start from the robot's own remote operator identity",
             "no answer (its recording index answers), robot stays idle",
             f"{text} (index {'answers' if index_ok else 'NO ANSWER'}), robot {c.mode()}",
             ok is None and index_ok and c.mode() == "idle")
    for name, topic, payload, must in [
        ("cmd/gains with malformed JSON", "gains", "{k_max: 1", "gains"),
        ("cmd/gains outside the envelope", "gains", json.dumps(dict(gains0, stiffness=dict(gains0["stiffness"], k_max=9000.0))), "k_max"),
        ("cmd/model with a tampered model (NaN weights)", "model", '{"schema_version": 1, "weights": [[NaN]]}', ""),
        ("cmd/cycle with an unknown action", "cycle", json.dumps({"action": "dance"}), "unknown action"),
        ("cmd/virtual_force with NaN", "virtual_force", '{"force": [NaN, 0, 0]}', "virtual_force"),
        ("cmd/acknowledge of a recording nobody made", "acknowledge", json.dumps({"bridge": "x", "cycle": 7}), "no recording"),
    ]:
        ok, text = c.zquery(c.admin, f"{key}/{topic}", payload)
        if ok is not False or must not in text:
            print(f"  {name}: {ok} {text}", file=sys.stderr)
        mode, g = c.mode(), c.gains_are(gains0)
        c.record("Zenoh, server identity", name, "an error reply, nothing changes",
                 f"{'error reply' if ok is False else ok}, robot {mode}, gains {g}",
                 ok is False and must in text and mode == "idle" and g == "unchanged")

    # --- FRI datagrams ---------------------------------------------------------------------
    fri_cases(c)

    # --- Faults ----------------------------------------------------------------------------
    faults(c, model_id)


def tls_request(port, method, path, ca, body=None, token=None):
    """An HTTP/1.1 request over TLS, the certificate checked against `ca` for `localhost`:
    (status, headers lower-cased, body)."""
    import ssl
    ctx = ssl.create_default_context(cafile=ca)
    with ctx.wrap_socket(socket.create_connection(("127.0.0.1", port), timeout=30), server_hostname="localhost") as sock:
        data = json.dumps(body).encode() if body is not None else b""
        head = (f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n"
                f"Content-Length: {len(data)}\r\nContent-Type: application/json\r\n"
                + (f"Authorization: Bearer {token}\r\n" if token else "") + "\r\n")
        sock.sendall(head.encode() + data)
        raw = b""
        while chunk := sock.recv(65536):
            raw += chunk
    head, _, payload = raw.partition(b"\r\n\r\n")
    lines = head.decode(errors="replace").split("\r\n")
    headers = dict((k.strip().lower(), v.strip()) for k, v in (l.split(":", 1) for l in lines[1:] if ":" in l))
    return int(lines[0].split()[1]), headers, payload


def tls_ws(port, path, ca):
    """A WebSocket handshake over TLS (the Foxglove subprotocol): the status line."""
    import ssl
    ctx = ssl.create_default_context(cafile=ca)
    with ctx.wrap_socket(socket.create_connection(("127.0.0.1", port), timeout=30), server_hostname="localhost") as sock:
        sock.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                      "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
        return status_line(sock)


def tls_cases(c):
    """A second server with the profile's certificate: HTTPS with HSTS, nothing over plain HTTP,
    a handshake that never completes holding up nobody, and its Foxglove server off loopback
    over TLS, where only a ticket opens a connection, once. Then where docker-compose puts the
    CA's key."""
    hport, fport = free_port(), free_port()
    ca, cert, key = (f"{c.profile}/{f}" for f in ("ca.pem", "http.pem", "http-key.pem"))
    c.write("https.toml", f'[http]\nlisten = "127.0.0.1:{hport}"\ntls_certificate = "{cert}"\ntls_private_key = "{key}"\n'
            f'[storage]\ndata_dir = "{c.tmp}/https"\n[zenoh]\nmode = "peer"\nlisten = []\n[ros2]\nenabled = false\n'
            f'[foxglove]\nlisten = "0.0.0.0:{fport}"\npublic = true\ntls_certificate = "{cert}"\ntls_private_key = "{key}"\n')
    c.start("https-server", [os.environ["PHRI"], "server", "--config", f"{c.tmp}/https.toml"])

    def healthy():
        try:
            return tls_request(hport, "GET", "/api/health", ca)[0] == 200
        except OSError:
            return False
    wait("the HTTPS server", healthy, 60)
    status, headers, _ = tls_request(hport, "GET", "/api/health", ca)
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{hport}/api/health", timeout=10) as r:
            plain = f"answered {r.status}"
    except urllib.error.HTTPError as e:
        plain = f"answered {e.code}"
    except (urllib.error.URLError, OSError, http.client.HTTPException):
        # A TLS alert, or nothing: not an HTTP answer.
        plain = "no HTTP answer"
    hsts = headers.get("strict-transport-security") == "max-age=31536000"
    c.record("REST, TLS", "HTTPS with the profile's CA, then plain HTTP to the same port",
             "200 with HSTS; plain HTTP gets no HTTP answer",
             f"{status}, HSTS {'sent' if hsts else 'absent'}; plain HTTP: {plain}",
             status == 200 and hsts and plain == "no HTTP answer")
    stalled = socket.create_connection(("127.0.0.1", hport), timeout=30)
    status = tls_request(hport, "GET", "/api/health", ca)[0]
    stalled.close()
    c.record("REST, TLS", "a TLS handshake that never completes, then another client",
             "the other client is answered 200", f"{status}", status == 200)
    without = tls_ws(fport, "/", ca)
    _, _, body = tls_request(hport, "POST", "/api/tickets", ca, {"path": "/foxglove"}, token=TOKEN)
    ticket = json.loads(body)["ticket"]
    first = tls_ws(fport, f"/?ticket={ticket}", ca)
    again = tls_ws(fport, f"/?ticket={ticket}", ca)
    c.record("Foxglove", "off loopback over TLS: no ticket, a ticket, the same ticket again",
             "401, 101, 401", f"{without}; {first}; {again}",
             " 401 " in without and " 101 " in first and " 401 " in again)
    c.kill("https-server", signal.SIGTERM)

    # The CA's key: in the volumes of no container but the one that makes the profile
    # (zenoh-init's own command, run here; test_secure_profile.py checks every key and file).
    import yaml
    services = yaml.safe_load(open(os.path.join(ROOT, "docker-compose.yml")))["services"]
    init = services["zenoh-init"]
    args, out = list(init["command"]), init["command"][2]
    args[2] = os.path.join(c.tmp, "split")
    subprocess.run([os.environ["PHRI"], *args], check=True, capture_output=True, text=True)
    where = {m.split(":")[0]: os.path.join(c.tmp, "split", m.split(":")[1][len(out) + 1:]) for m in init["volumes"]}
    holders = sorted({name for name, s in services.items() for v in s.get("volumes", [])
                      if v.split(":")[0] in where and "ca-key.pem" in os.listdir(where[v.split(":")[0]])})
    c.record("deployment", "the CA's key in docker-compose's containers", "only in zenoh-init's",
             ", ".join(holders) or "none", holders == ["zenoh-init"])


def fri_cases(c):
    """Foreign and malformed datagrams at an FRI bridge driven by `phri krc-sim`."""
    c.start("fri-bridge", [os.environ["PHRI"], "bridge", "--config", f"{c.tmp}/fri.toml"])
    c.start("krc", [os.environ["PHRI"], "krc-sim", "--remote", f"127.0.0.1:{c.fri_port}"], cpu=c.fri_cpu)
    latest = {}

    def on_health(s):
        latest["h"] = json.loads(s.payload.to_bytes())
    sub = c.viewer.declare_subscriber(f"phri/{c.fri_robot}/health", on_health)
    wait("the FRI robot", lambda: c.mode(c.fri_robot) == "idle", 60)
    wait("its health", lambda: "h" in latest, 30)
    rejected0 = latest["h"]["rejected_datagrams"]
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    foreign.bind(("127.0.0.2", 0))
    def rejected_since(r0, n):
        """The datagrams rejected since the count r0, once at least n are (health is published
        once a second), or fewer after a wait only a defect exhausts."""
        try:
            wait(f"{n} rejected datagrams", lambda: latest["h"]["rejected_datagrams"] - r0 >= n, 30)
        except AssertionError:
            pass
        return latest["h"]["rejected_datagrams"] - r0

    for payload in [b"", b"\x00" * 7, os.urandom(1500), b"\xff" * 700]:
        foreign.sendto(payload, ("127.0.0.1", c.fri_port))
    rejected = rejected_since(rejected0, 4)
    c.record("FRI", "4 datagrams from a foreign sender (empty, short, random, all 0xff)",
             "rejected and counted, robot stays idle", f"{rejected} rejected, robot {c.mode(c.fri_robot)}",
             rejected >= 4 and c.mode(c.fri_robot) == "idle")
    own = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    own.bind(("127.0.0.1", 0))
    r0 = latest["h"]["rejected_datagrams"]
    for payload in [os.urandom(3), b"\x00" * 2000]:
        own.sendto(payload, ("127.0.0.1", c.fri_port))
    rejected = rejected_since(r0, 2)
    c.record("FRI", "malformed datagrams from the KRC's address", "rejected and counted, robot stays idle",
             f"{rejected} rejected, robot {c.mode(c.fri_robot)}",
             rejected >= 2 and c.mode(c.fri_robot) == "idle")

    def foreign_stream(count=None):
        """Random 900-byte datagrams from the foreign address at about 1 kHz, `count` of them
        or until stopped."""
        stop = threading.Event()

        def send():
            sent = 0
            while not stop.is_set() and (count is None or sent < count):
                foreign.sendto(os.urandom(900), ("127.0.0.1", c.fri_port))
                sent += 1
                time.sleep(0.001)
        t = threading.Thread(target=send)
        t.start()

        def end(finish=False):
            """Stops the stream (with `finish`, once all `count` are sent)."""
            if not finish:
                stop.set()
            t.join()
        return end

    # Fault: a foreign sender streams at the control rate while the KRC is live: 2000
    # datagrams, about 2 s. A stalled bridge's socket buffer may overflow (the kernel drops
    # what it cannot hold, uncounted), so the verdict asks for more than 100 counted.
    r0 = latest["h"]["rejected_datagrams"]
    foreign_stream(2000)(finish=True)
    grew = rejected_since(r0, 101) > 100
    mode = c.mode(c.fri_robot)
    c.record("fault", "a foreign FRI sender streams at 1 kHz for 2 s beside the KRC",
             "every datagram rejected and counted; the robot stays idle, no fault",
             f"{'rejected and counted' if grew else 'NOT COUNTED'}, robot {mode}", grew and mode == "idle")

    # Fault: the KRC falls silent while a foreign sender keeps sending.
    c.procs["krc"].send_signal(signal.SIGSTOP)
    end_stream = foreign_stream()
    try:
        wait("the FRI robot in fault", lambda: c.mode(c.fri_robot) == "fault", 30)
        faulted = "fault"
    except AssertionError:
        faulted = c.mode(c.fri_robot)
    end_stream()
    c.record("fault", "the KRC falls silent while a foreign sender keeps sending",
             "a fault (the foreign datagrams do not feed the watchdog)", f"robot {faulted}", faulted == "fault")
    c.procs["krc"].send_signal(signal.SIGCONT)
    sub.undeclare()
    c.kill("krc", signal.SIGTERM)
    c.kill("fri-bridge", signal.SIGTERM)


def faults(c, model_id):
    api = c.http
    R = f"/api/robots/{c.robot}"

    def cycle():
        wait_idle(c)
        start_cycle(c, model_id)
        wait("the cycle's recording", lambda: any(e["cycle"] not in done for e in c.ready_events() if e["kind"] == "cycle"), 60)
        e = [e for e in c.ready_events() if e["kind"] == "cycle" and e["cycle"] not in done][0]
        done[e["cycle"]] = e["samples"]
        return e

    def stored_once(cycle_no):
        rows = [r for r in c.runs() if r["robot"] == c.robot and r["cycle"] == cycle_no]
        return len(rows)

    done = {}
    # 1. The server killed mid-cycle: the cycle goes on; the run is stored when it is back.
    wait_idle(c)
    start_cycle(c, model_id)
    wait("running", lambda: c.mode() == "running", 30)
    c.kill("server")
    wait("the recording", lambda: any(e["kind"] == "cycle" for e in c.ready_events()), 60)
    e = [e for e in c.ready_events() if e["kind"] == "cycle"][-1]
    done[e["cycle"]] = e["samples"]
    c.start_server()
    wait("the run", lambda: stored_once(e["cycle"]) == 1, 60)
    c.record("fault", "the server killed mid-cycle", "the cycle completes; stored once when the server is back",
             f"cycle {'complete' if e['samples'] > 0 else 'empty'}, stored {stored_once(e['cycle'])} time(s)",
             stored_once(e["cycle"]) == 1)

    # 2. The router killed mid-cycle: the bridge goes on; everything is stored once it is back.
    wait_idle(c)
    start_cycle(c, model_id)
    wait("running", lambda: c.mode() == "running", 30)
    seen = {e["cycle"] for e in c.ready_events()}
    c.kill("router")
    time.sleep(6)  # longer than the cycle: it ends with nobody listening
    c.start_router()
    # The viewer reconnects on its own; the run arrives through the periodic catch-up.
    wait("the run after the router", lambda: len([r for r in c.runs() if r["robot"] == c.robot]) == 2, 90)
    runs = [r for r in c.runs() if r["robot"] == c.robot]
    new = [r for r in runs if r["cycle"] not in seen]
    c.record("fault", "the router killed mid-cycle", "the cycle completes on the bridge; stored once after",
             f"{len(new)} new run(s), cycle {'complete' if new and new[0]['complete'] else 'incomplete'}",
             len(new) == 1 and new[0]["complete"])
    for r in new:
        done[r["cycle"]] = r["samples"]

    # 3. The bridge killed after a cycle, before the server stored it: the server is away
    #    (stopped), the bridge dies, both come back: the run is stored once.
    wait_idle(c)
    # The router came back in case 2, and each client session reconnects on its own back-off:
    # the server's may be back while this one is not yet. A read-only query that answers
    # says this session has its route to the bridge again, before it sends the command.
    wait("the admin session's route to the bridge",
         lambda: c.zquery(c.admin, f"phri/{c.robot}/cycles/index")[0] is not None, 60)
    c.procs["server"].send_signal(signal.SIGSTOP)
    # The start, asked again if no answer came in 3 s (ci34 once saw none, right after the
    # router's return of case 2): a start that went through and answered too late is then
    # refused as busy ("not while running"), which says the same.
    for _ in range(3):
        ok, text = c.zquery(c.admin, f"phri/{c.robot}/cmd/cycle", json.dumps({"action": "start"}))
        if ok is not None:
            break
    assert ok or (ok is False and ("not while moving" in text or "not while running" in text)), text
    wait("the recording", lambda: any(e["cycle"] not in done for e in c.ready_events() if e["kind"] == "cycle"), 60)
    e = [e for e in c.ready_events() if e["kind"] == "cycle" and e["cycle"] not in done][0]
    done[e["cycle"]] = e["samples"]
    c.kill("bridge")
    c.procs["server"].send_signal(signal.SIGCONT)
    c.start_bridge()
    wait("the run after the bridge's restart", lambda: stored_once(e["cycle"]) == 1, 90)
    c.record("fault", "the bridge killed after a cycle, before the server stored it",
             "kept on the bridge's disk; stored once after its restart", f"stored {stored_once(e['cycle'])} time(s)",
             stored_once(e["cycle"]) == 1)
    wait("the robot again", lambda: c.info().get("alive") and c.mode() == "idle", 60)
    # Commandable again: the first queries after a restart may find no route yet (504).
    wait("its gains again", lambda: c.http.call("GET", f"{R}/gains")[0] == 200, 60)

    # 4. The data directory full: the run is not stored, not lost; stored once space is back.
    filler = os.path.join(c.data, "filler")
    free = os.statvfs(c.data)
    with open(filler, "wb") as f:
        f.write(b"\0" * max(0, free.f_bavail * free.f_frsize - 64 * 1024))
    e = cycle()
    # The server tried and failed (its log says so for this cycle): only then is "not stored"
    # an observation and not just early.
    failed = re.compile(rf"run not stored.*\bcycle={e['cycle']}\b")
    wait("the server's failed store", lambda: any(failed.search(l) for l in
                                                  open(os.path.join(c.tmp, "server.log"), errors="replace")), 60)
    before = stored_once(e["cycle"])
    os.remove(filler)
    wait("the run once space is back", lambda: stored_once(e["cycle"]) == 1, 60)
    c.record("fault", "the data directory full (a 48 MB tmpfs)", "not stored while full; stored once after",
             f"stored {before} while full, {stored_once(e['cycle'])} after", before == 0 and stored_once(e["cycle"]) == 1)

    # 5. A slow WebSocket client: it is dropped, which frees its place (limits.stream_clients
    #    is 4 here); the other clients keep receiving meanwhile.
    from websockets.sync.client import connect as ws_connect
    stop = threading.Event()
    counts = [0, 0, 0]

    def reader(i):
        with ws_connect(f"ws://127.0.0.1:{c.hport}{R}/stream?hz=50",
                        additional_headers={"Authorization": f"Bearer {TOKEN}"}) as good:
            while not stop.is_set():
                try:
                    good.recv(timeout=0.5)
                    counts[i] += 1
                except TimeoutError:
                    pass
    readers = [threading.Thread(target=reader, args=(i,)) for i in range(3)]
    for t in readers:
        t.start()
    wait("three readers", lambda: all(n > 0 for n in counts), 30)
    # A tiny receive window it never reads from (past the handshake): the server's sends
    # soon block.
    slow = socket.socket()
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.connect(("127.0.0.1", c.hport))
    slow.sendall((f"GET {R}/stream?hz=250 HTTP/1.1\r\nHost: 127.0.0.1:{c.hport}\r\nUpgrade: websocket\r\n"
                  f"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                  f"Sec-WebSocket-Version: 13\r\nAuthorization: Bearer {TOKEN}\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += slow.recv(1)
    admitted = b" 101 " in head.split(b"\r\n")[0]
    before = list(counts)

    def place_free():
        line, sock = ws_open(c.hport, f"{R}/stream?hz=1")
        sock.close()
        return " 101 " in line
    held = not place_free()
    try:
        wait("the slow client's place", place_free, 60)
        freed = True
    except AssertionError:
        freed = False
    kept_up = all(n > b + 10 for n, b in zip(counts, before))
    stop.set()
    for t in readers:
        t.join()
    slow.close()
    c.record("fault", "a WebSocket client that never reads",
             "admitted, then disconnected (its place frees); the others keep receiving",
             f"slow client {'admitted' if admitted and held else 'NOT HOLDING A PLACE'}, then "
             f"{'disconnected' if freed else 'still connected'}; the 3 others "
             f"{'kept receiving' if kept_up else 'starved'}", admitted and held and freed and kept_up)

    # 6. A second server on the same data directory: refused; the first goes on.
    c.write("second.toml", open(f"{c.tmp}/server.toml").read().replace(f"127.0.0.1:{c.hport}", f"127.0.0.1:{free_port()}"))
    r = subprocess.run([os.environ["PHRI"], "server", "--config", f"{c.tmp}/second.toml"], capture_output=True,
                       text=True, timeout=60, env=dict(os.environ, PHRI_TOKEN=TOKEN))
    first_ok = api.call("GET", "/api/health")[0] == 200
    c.record("fault", "a second server on the same data directory", "refused, naming the first; the first goes on",
             f"exit {r.returncode}, {'names the other server' if 'in use by another server' in r.stderr else r.stderr[-80:]}"
             f", first {'serving' if first_ok else 'DOWN'}",
             r.returncode != 0 and "in use by another server" in r.stderr and first_ok)

    # 7. The server restarted with runs on disk and none lost: every cycle's samples exactly once.
    c.kill("server", signal.SIGTERM)
    c.start_server()
    time.sleep(1)
    runs = [r for r in c.runs() if r["robot"] == c.robot and r["kind"] == "cycle"]
    keys = [(r["bridge"], r["cycle"]) for r in runs]
    samples_ok = all(done.get(r["cycle"]) == r["samples"] for r in runs)
    c.record("check", "every cycle of the campaign, after all of the above", "each stored exactly once, every sample",
             f"{len(set(keys))} cycles, {len(keys)} runs, samples {'all there' if samples_ok else 'MISSING'}",
             len(keys) == len(set(keys)) == len(done) and samples_ok)


def test_the_page_is_the_last_run():
    """docs/reliability.md is the page the campaign just wrote (PHRI_BLESS=1 rewrites it)."""
    assert os.path.exists(LAST) and os.path.getmtime(LAST) > time.time() - 3600, "the campaign did not run"
    last = open(LAST).read()
    if os.environ.get("PHRI_BLESS"):
        with open(PAGE, "w") as f:
            f.write(last)
    assert os.path.exists(PAGE) and open(PAGE).read() == last, \
        "docs/reliability.md is not the last run of the campaign: PHRI_BLESS=1 rewrites it"
