"""The secured Zenoh profile of config/zenoh/ as shipped (only the certificates, the port and
the paths are the test's): TLS, user/password authentication and access control. The
server's router serves a bridge over TLS; the server commands it; a viewer subscribes and
reads recordings but its commands are refused; a wrong password does not connect."""
import json
import os
import subprocess
import tempfile
import urllib.request

import zenoh

from helpers import free_port, wait

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOKEN = "secure-test-token-0123456789"


def rest(method, url, body=None):
    req = urllib.request.Request(url, method=method, data=body and json.dumps(body).encode(),
                                 headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


def localise(name, tmp, port):
    """The shipped file with the test's certificates, dictionary and port."""
    with open(os.path.join(ROOT, "config/zenoh", name)) as f:
        text = f.read()
    text = text.replace("config/zenoh/certs/", os.path.join(tmp, "certs") + "/")
    text = text.replace("config/zenoh/users.txt", os.path.join(ROOT, "config/zenoh/users.txt"))
    text = text.replace(":7447", f":{port}")
    path = os.path.join(tmp, name)
    with open(path, "w") as f:
        f.write(text)
    return path


def test_tls_passwords_and_access_control():
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([os.path.join(ROOT, "config/zenoh/make-certs.sh"), "localhost"], check=True,
                       env=dict(os.environ, CERTS_DIR=os.path.join(tmp, "certs")), capture_output=True)
        zport, http = free_port(), free_port()
        robot = "sec%d" % os.getpid()
        with open(os.path.join(tmp, "server.toml"), "w") as f:
            f.write(f'[http]\nlisten = "127.0.0.1:{http}"\n[storage]\ndata_dir = "{tmp}/data"\n'
                    f'[zenoh]\nconfig_file = "{localise("server-secure.json5", tmp, zport)}"\n')
        with open(os.path.join(tmp, "bridge.toml"), "w") as f:
            f.write(f'robot = "{robot}"\nbackend = "sim"\n[realtime]\npriority = 0\nlock_memory = false\n'
                    f'[zenoh]\nconfig_file = "{localise("bridge-secure.json5", tmp, zport)}"\n')
        viewer_conf = localise("viewer-secure.json5", tmp, zport)
        env = dict(os.environ, PHRI_TOKEN=TOKEN)
        procs = [subprocess.Popen([os.environ["PHRI"], "server", "--config", f"{tmp}/server.toml"], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
        base = f"http://127.0.0.1:{http}/api"
        session = None
        try:
            wait("the server", lambda: rest("GET", f"{base}/health"))
            procs.append(subprocess.Popen([os.environ["PHRI"], "bridge", "--config", f"{tmp}/bridge.toml"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            # The bridge reached the router over TLS as "bridge"; the server commands it.
            # Alive (its liveliness token, declared once its queryables answer), not only
            # publishing: state flows a moment before the bridge takes commands.
            wait("the robot over TLS", lambda: (lambda r: r["alive"] and r.get("state"))(
                rest("GET", f"{base}/robots/{robot}")))
            # Alive does not yet mean that every query route through the TLS router is in
            # place: a GET right after it once answered 404 (not connected) in CI; retried.
            gains = wait("the gains over TLS", lambda: rest("GET", f"{base}/robots/{robot}/gains"), 20)
            gains["stiffness"]["k_max"] = 1800.0
            assert rest("PUT", f"{base}/robots/{robot}/gains", gains)["stiffness"]["k_max"] == 1800.0

            session = zenoh.open(zenoh.Config.from_file(viewer_conf))
            states = []
            sub = session.declare_subscriber(f"phri/{robot}/state", lambda s: states.append(s))
            wait("state for the viewer", lambda: len(states) > 10, 20)
            sub.undeclare()
            index = [r for r in session.get(f"phri/{robot}/cycles/index", timeout=5.0) if r.ok is not None]
            assert index, "the viewer reads recordings"
            # A valid command from the viewer never reaches the bridge: no answer at all.
            gains["stiffness"]["k_max"] = 1500.0
            answers = list(session.get(f"phri/{robot}/cmd/gains", payload=json.dumps(gains), timeout=3.0))
            assert not answers, "the router refuses the viewer's command"
            assert rest("GET", f"{base}/robots/{robot}/gains")["stiffness"]["k_max"] == 1800.0
            session.close()
            session = None

            # A wrong password does not connect.
            with open(viewer_conf) as f:
                bad = f.read().replace("change-me-viewer", "wrong-password")
            with open(os.path.join(tmp, "bad.json5"), "w") as f:
                f.write(bad)
            try:
                s = zenoh.open(zenoh.Config.from_file(os.path.join(tmp, "bad.json5")))
            except Exception:
                s = None
            if s is not None:
                s.close()
                raise AssertionError("a wrong password connected")
        finally:
            if session is not None:
                session.close()
            for p in reversed(procs):
                p.terminate()
                p.wait(timeout=20)
