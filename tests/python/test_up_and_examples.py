"""`phri up` as a newcomer runs it (a fresh data directory, the example seeded, Ctrl-C stops
everything), and the scripting examples of examples/python run against it."""
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile

from helpers import free_port, get, wait

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOKEN = "up-test-token-0123456789"


def up(data, http, zport, phri=None, cwd=None):
    # stderr into a file, not a pipe nobody reads while the test runs: the children inherit it.
    log = open(os.path.join(os.path.dirname(data), "up.log"), "a+")
    p = subprocess.Popen(
        [phri or os.environ["PHRI"], "up", "--http", f"127.0.0.1:{http}", "--zenoh",
         f"tcp/127.0.0.1:{zport}", "--data-dir", data],
        env=dict(os.environ, PHRI_TOKEN=TOKEN), stdout=subprocess.DEVNULL, stderr=log, text=True,
        cwd=cwd)
    p.log = log
    return p


def up_log(p):
    p.log.flush()
    p.log.seek(0)
    return p.log.read()


def test_up_seeds_serves_runs_the_examples_and_stops_cleanly():
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "data")
        http, zport = free_port(), free_port()
        while zport == http:
            zport = free_port()
        base = f"http://127.0.0.1:{http}"
        # A copy of the binary, run from a directory without the source tree: it must bring
        # its dashboard (embedded at build time) and its example with it.
        os.makedirs(os.path.join(tmp, "bin"))
        phri = os.path.join(tmp, "bin", "phri")
        shutil.copy2(os.environ["PHRI"], phri)
        p = up(data, http, zport, phri=phri, cwd=tmp)
        try:
            try:
                robots = wait("the robot", lambda: [r for r in get(f"{base}/api/robots") if r["alive"]])
            except AssertionError:
                raise AssertionError(f"no live robot; phri up said:\n{up_log(p)}")
            assert robots[0]["id"] == "lwr"
            assert len(get(f"{base}/api/demonstrations")) == 1
            models = get(f"{base}/api/models")
            assert len(models) == 1 and models[0]["tau_s"] == 13.7
            page = get(f"{base}/").decode()
            assert "phri dashboard" in page
            assets = re.findall(r'(?:src|href)="\./(assets/[^"]+)"', page)
            assert any(a.endswith(".js") for a in assets) and any(a.endswith(".css") for a in assets), page
            for a in assets:
                assert len(get(f"{base}/{a}")) > 100, a

            # Zenoh on loopback takes an identity (docs/topics.md): phri up wrote its own, mode
            # 0600 in a directory of mode 0700, and the examples, run where phri up runs, find
            # theirs there with no flag.
            profile = os.path.join(data, "zenoh")
            assert stat.S_IMODE(os.stat(profile).st_mode) == 0o700
            assert all(stat.S_IMODE(os.stat(os.path.join(profile, f)).st_mode) == 0o600 for f in os.listdir(profile))
            sub = subprocess.run(
                [sys.executable, os.path.join(ROOT, "examples/python/subscribe.py"), "--count", "5"],
                capture_output=True, text=True, timeout=60, cwd=tmp)
            assert sub.returncode == 0, sub.stderr
            rows = sub.stdout.strip().splitlines()
            assert len(rows) == 6 and rows[1].split()[0] == "lwr", sub.stdout

            out = os.path.join(tmp, "run.mcap")
            flow = subprocess.run(
                [sys.executable, os.path.join(ROOT, "examples/python/rest_workflow.py"),
                 "--server", base, "--token", TOKEN, "--out", out],
                capture_output=True, text=True, timeout=180)
            assert flow.returncode == 0, flow.stdout + flow.stderr
            assert "learnt from run" in flow.stdout and os.path.getsize(out) > 1000
            # Nobody touched the arm: the 3 s demonstration runs 3 s (+- 3 %) on the simulated
            # LWR4+ with its residual friction, and retraining from it keeps tau_s.
            duration = float(re.search(r"\): ([0-9.]+) s, final tau", flow.stdout).group(1))
            tau_s = float(re.search(r"tau_s ([0-9.]+) s", flow.stdout).group(1))
            assert abs(duration / 3.0 - 1) < 0.03 and abs(tau_s / 3.0 - 1) < 0.03, flow.stdout

            # The remote operator's example jogs the idle arm: 20 N along +x for 1 s is 0.1 m/s.
            def position():
                st = get(f"{base}/api/robots/lwr")["state"]
                return st["mode"], st["p"]
            wait("the robot idle after the workflow", lambda: position()[0] == "idle")
            before = position()[1]
            # The viewer's identity may not jog: the router drops its samples, the arm stays.
            held = subprocess.run(
                [sys.executable, os.path.join(ROOT, "examples/python/teleop.py"), "--config",
                 os.path.join(profile, "viewer.json5"), "--pattern", "line", "--force", "20", "--seconds", "1"],
                capture_output=True, text=True, timeout=60, cwd=tmp)
            assert held.returncode == 0, held.stdout + held.stderr
            still = position()[1]
            assert max(abs(a - b) for a, b in zip(still, before)) < 0.002, (before, still)
            jog = subprocess.run(
                [sys.executable, os.path.join(ROOT, "examples/python/teleop.py"),
                 "--pattern", "line", "--force", "20", "--seconds", "1"],
                capture_output=True, text=True, timeout=60, cwd=tmp)
            assert jog.returncode == 0 and "sent" in jog.stdout, jog.stdout + jog.stderr
            # Along +x, and only along it (how far depends on how steadily this host let the
            # example send: a stalled sender meets the deadman sooner).
            after = wait("the jog along +x", lambda: (lambda m, p: p if p[0] - before[0] > 0.01 else None)(*position()), 10)
            assert abs(after[1] - before[1]) < 0.005 and abs(after[2] - before[2]) < 0.005, (before, after)

            # Its latency mode, whose figures docs/teleop.md quotes: a figure, not a threshold;
            # only that every step was seen applied and timed.
            wait("the robot idle after the jog", lambda: position()[0] == "idle")
            lat = subprocess.run(
                [sys.executable, os.path.join(ROOT, "examples/python/teleop.py"), "--latency", "40"],
                capture_output=True, text=True, timeout=120, cwd=tmp)
            assert lat.returncode == 0, lat.stdout + lat.stderr
            print(lat.stdout)
            figures = re.findall(r"p50 ([0-9.]+) ms, p95 ([0-9.]+) ms, max ([0-9.]+) ms \((\d+) steps\)", lat.stdout)
            assert len(figures) == 2 and all(int(n) == 40 for *_, n in figures), lat.stdout
            assert all(float(a) > 0 for a, *_ in figures), lat.stdout
        finally:
            p.send_signal(signal.SIGINT)
            code = p.wait(timeout=60)
        assert code == 0, up_log(p)
        # Started again on the same directory: nothing is seeded twice.
        p = up(data, http, zport)
        try:
            wait("the server", lambda: get(f"{base}/api/health"))
            assert len(get(f"{base}/api/models")) == 3  # the example, the workflow and its retrained one
            assert len(get(f"{base}/api/demonstrations")) == 2
        finally:
            p.send_signal(signal.SIGINT)
            assert p.wait(timeout=60) == 0
