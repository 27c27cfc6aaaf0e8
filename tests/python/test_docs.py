"""Every command shown in the documentation is run by a test.

The commands are read from the Markdown itself: each line of a ```sh block, each ```python
block, and each inline `cargo ...` span of README.md, ARCHITECTURE.md and docs/*.md.
`test_every_command_shown_is_known_here` fails for a command no test here runs (add it to
COMMANDS and run it) and for a command of COMMANDS the docs no longer show. The other tests run
the commands as written, from a scratch directory under target/docs-test (cargo finds the
workspace from there; `config` and `examples` are linked in), so their files land there. The few changes are
named in COMMANDS: a benchmark or latency run is shortened, criterion benchmarks run once each
(`-- --test`), never their measurement.

scripts/test runs ./scripts/setup first, so `cargo run --release` finds its binaries built.
"""
import csv
import difflib
import glob
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import urllib.error
import sys

from helpers import get, post, wait

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOCS = ["README.md", "ARCHITECTURE.md"] + sorted(
    os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "docs", "*.md")))

# Each command the docs show, as they show it, with the test that runs it or what runs it.
# "shorter": the test runs it with these replacements (a long measurement, shortened).
COMMANDS = {
    # docs/ros2.md
    "export RMW_IMPLEMENTATION=rmw_zenoh_cpp": "no ROS install here",
    "ros2 node list": "no ROS install here",
    "ros2 topic list": "no ROS install here",
    "ros2 topic echo /lwr/joint_states": "no ROS install here",
    "ros2 topic hz /lwr/signals/tau": "no ROS install here",
    "ros2 service call /lwr/start_cycle std_srvs/srv/Trigger": "no ROS install here",
    'ros2 topic pub -r 100 /lwr/operator_force geometry_msgs/msg/WrenchStamped "{wrench: {force: {x: 5.0}}}"': "no ROS install here",
    "phri ros2 mcap data/runs/<run>.mcap": "test_ros2",
    "phri ros2 mcap data/runs/<run>.mcap -o run.mcap": "test_ros2",
    # docs/benchmarks.md
    "PHRI=target/release/phri .venv/bin/python scripts/ros2_loop.py --seconds 60": "test_ros2_loop_figure",
    # README
    "cargo run --release -- dmp train examples/data/paper_movement.csv --out model.json": "test_dmp_train_and_rollout",
    "cargo run --release -- dmp rollout model.json --out rollout.csv": "test_dmp_train_and_rollout",
    "cargo run --release -- sim --scenario repair --out out/repair": "test_sim_scenarios",
    "cargo run --release": "test_up_as_the_readme_says",
    "cargo run --release -- server --config config/server.toml": "test_server_bridge_and_topics_snippet",
    "cargo run --release -- bridge --config config/bridge.toml": "test_server_bridge_and_topics_snippet",
    "./scripts/test": ".ci/run",
    "cargo bench --workspace": "test_benchmarks_run_once",
    # docs/benchmarks.md
    "cargo bench --workspace --bench control": "test_benchmarks_run_once",
    "cargo bench --workspace --bench sim": "test_benchmarks_run_once",
    "cargo bench --workspace --bench fri": "test_benchmarks_run_once",
    "cargo bench --workspace --bench api": "test_benchmarks_run_once",
    "cargo build --release --workspace --examples && ./target/release/examples/loopback_latency": "test_latency_examples",
    "cargo build --release --workspace --examples": "test_latency_examples",
    "./target/release/examples/loop_latency --seconds 60 --bare --load": "test_latency_examples",
    "./target/release/examples/loop_latency --seconds 60 --load": "test_latency_examples",
    "./target/release/examples/loop_latency --seconds 60": "test_latency_examples",
    "cargo build --release && .venv/bin/python scripts/bench_ws_load.py --seconds 30": "test_ws_load_bench",
    "cd dashboard && PHRI_BENCH_FILL_S=31 PHRI=../target/release/phri node tests/e2e.mjs": "test_dashboard_bench",
    "ls -l target/release/phri target/release/phri-bridge target/release/phri-server": "test_binary_sizes_match_the_page",
    # docs/control.md, docs/reproduction.md
    "cargo build --release --workspace --examples && ./target/release/examples/smoothing_window": "test_examples_of_the_method",
    "cargo build --release --workspace --examples && ./target/release/examples/tau_sensitivity": "test_examples_of_the_method",
    "cargo run --release -- sim --scenario repair --out out/repair --friction 0": "test_sim_scenarios",
    "cargo run --release -- sim report": "test_sim_report_matches_the_page",
    "cargo run --release -- sim sweep --out out/sweep": "test_sim_sweep",
    # docs/configuration.md
    "cargo run --release -- bridge --config config/bridge.toml --check": "test_config_checks",
    "cargo run --release -- server --config config/server.toml --check": "test_config_checks",
    "cargo run --release -- zenoh init zenoh": "test_config_checks",
    "cargo run --release -- bridge --config config/compose/bridge.toml --check": "test_config_checks",
    "cargo run --release -- server --config config/compose/server.toml --check": "test_config_checks",
    "cargo run --release -- server openapi --format markdown > docs/rest.md": "test_rest_reference_command",
    # docs/dashboard.md
    "cargo run --release -- server openapi --format typescript > dashboard/src/rest.ts": "test_rest_reference_command",
    # docs/deployment.md
    "export PHRI_TOKEN=$(openssl rand -hex 24)": "no Docker engine here",
    "docker compose up --build": "no Docker engine here",
    # docs/fri.md
    "cargo install cargo-fuzz --locked": "fuzzing by hand",
    "cd fri && RUSTC_BOOTSTRAP=1 cargo fuzz run decode -- -max_total_time=60": "fuzzing by hand",
    # docs/real-robot.md
    "cargo run --release -- up --backend fri --fri-bind 127.0.0.1:49938 --krc-address 127.0.0.1": "test_up_with_fri_and_krc_sim",
    "cargo run --release -- krc-sim --remote 127.0.0.1:49938 --verbose": "test_up_with_fri_and_krc_sim",
    # docs/testing.md
    "scripts/stress 3": "stress by hand",
    "cargo fmt --all -- --check": "scripts/test",
    "cargo clippy --workspace --all-targets --locked": "scripts/test",
    "cargo doc --workspace --no-deps --locked": "scripts/test",
    "cargo test --release --workspace --locked --no-fail-fast": "scripts/test",
    "cargo nextest run --release --workspace --locked --no-fail-fast": "scripts/test",
    "cargo test --release --workspace --locked --doc": "scripts/test",
    # docs/topics.md: the Python snippets, by their first line
    "python: import json, zenoh": "test_up_as_the_readme_says",
    "python: import zenoh": "test_up_as_the_readme_says",
    "python: import json, time, zenoh": "test_up_as_the_readme_says",
    "cargo run --release --example zenoh_peer -- --config data/zenoh/server.json5 --peer lwr 3": "test_interop",
    "cargo run --release --example zenoh_peer -- --config zenoh/server.json5 --peer lwr 3": "test_interop",
}

# What the table's non-test entries mean; each is checked where it can be.
ELSEWHERE = {
    "test_interop": "tests/python/test_interop.py takes each configuration snippet from docs/topics.md and "
                    "runs it against phri up and zenohd, and runs examples/zenoh_peer.rs (built by the "
                    "release build) with both kinds of arguments",
    "scripts/test": "scripts/test runs it verbatim (or scripts/cargo-env, which it sources)",
    ".ci/run": ".ci/run runs it on a clean clone",
    "no Docker engine here": "this machine has no Docker engine and no registry; the compose file "
                             "is validated against the Compose specification by scripts/test "
                             "and its configurations are checked against a generated profile by test_config_checks",
    "stress by hand": "scripts/stress runs both suites three times under a CPU load, the better part of an "
                      "hour: a documented command, not part of the test command (docs/testing.md records a run)",
    "no ROS install here": "there is no ROS 2 installation on these machines: tests/python/test_ros2.py "
                           "checks what these tools read (keys, liveliness tokens, type hashes, CDR, "
                           "attachments) with decoders we did not write (docs/ros2.md)",
    "test_ros2": "tests/python/test_ros2.py runs `phri ros2 mcap` on a run's file and compares what it "
                 "writes, message for message, with the REST endpoint's ROS 2 MCAP",
    "fuzzing by hand": "fuzzing is a documented command, not part of the test command: cargo-fuzz "
                       "compiles from source and the fuzzer runs for minutes (docs/fri.md)",
}


def shown():
    """(file, line, command) for every command the docs show."""
    out = []
    for doc in DOCS:
        lines = open(os.path.join(ROOT, doc)).read().splitlines()
        fence = None
        pending = ""
        for n, line in enumerate(lines, 1):
            if line.startswith("```"):
                if fence is None:
                    fence = line[3:].strip()
                    if fence == "python":
                        out.append((doc, n + 1, "python: " + lines[n].strip()))
                else:
                    fence = None
                continue
            if fence == "sh":
                text = re.sub(r"\s+#.*$", "", line).strip()
                if not text or text.startswith("#"):
                    continue
                if text.endswith("\\"):
                    pending += text[:-1] + " "
                    continue
                out.append((doc, n, pending + text))
                pending = ""
            elif fence is None:
                for span in re.findall(r"`([^`]+)`", line):
                    if span.startswith("cargo ") and " " in span[6:] or span == "cargo run --release":
                        out.append((doc, n, span))
    return out


def cmd(text):
    """`text` as the docs show it (failing if they no longer do)."""
    assert text in {c for _, _, c in shown()}, f"the docs no longer show `{text}`"
    return text


def test_every_command_shown_is_known_here():
    unknown = [f"{d}:{n}: {c}" for d, n, c in shown() if c not in COMMANDS]
    assert not unknown, "commands in the docs that no test runs (add them to tests/python/test_docs.py):\n" + "\n".join(unknown)
    gone = sorted(set(COMMANDS) - {c for _, _, c in shown()})
    assert not gone, f"commands of tests/python/test_docs.py the docs no longer show: {gone}"
    tests = {name for name in globals() if name.startswith("test_")}
    for c, by in COMMANDS.items():
        assert by in tests or by in ELSEWHERE, f"`{c}`: {by} is neither a test here nor explained"


def test_commands_run_elsewhere_are_run_there_verbatim():
    # scripts/test and the file it sources for its cargo commands.
    script = "".join(open(os.path.join(ROOT, f)).read() for f in ("scripts/test", "scripts/cargo-env"))
    assert ". scripts/cargo-env" in script
    for c, by in COMMANDS.items():
        if by == "scripts/test":
            assert c in script, f"scripts/test does not run `{c}` as the docs show it"
    assert "./scripts/test" in open(os.path.join(ROOT, ".ci/run")).read()
    compose = open(os.path.join(ROOT, "docker-compose.yml")).read()
    assert "PHRI_TOKEN" in compose


# ---------------------------------------------------------------------------------------------

def scratch(name):
    """A clean directory under target/docs-test, with the repository's config/ and examples/
    linked in."""
    d = os.path.join(ROOT, "target", "docs-test", name)
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    for shared in ("config", "examples"):
        os.symlink(os.path.join(ROOT, shared), os.path.join(d, shared))
    return d


def run(text, cwd, timeout=600, **replace):
    for old, new in replace.items():
        assert old in text, (old, text)
        text = text.replace(old, new)
    p = subprocess.run(["bash", "-c", text], cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"`{text}` exited {p.returncode}:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout + p.stderr


class Started:
    """A long-running command, started as a terminal would (its own process group) and stopped
    as Ctrl-C stops it: SIGINT to the group, then a clean exit is expected."""

    def __init__(self, text, cwd, env=None):
        self.text = text
        self.log = open(os.path.join(cwd, re.sub(r"\W+", "_", text)[:60] + ".log"), "w+")
        self.p = subprocess.Popen(["bash", "-c", "exec " + text], cwd=cwd, stdout=self.log,
                                  stderr=subprocess.STDOUT, start_new_session=True,
                                  env=dict(os.environ, **(env or {})))

    def output(self):
        self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def wait_for(self, what, limit=120):
        def seen():
            assert self.p.poll() is None, f"`{self.text}` exited {self.p.returncode}:\n{self.output()[-3000:]}"
            return what in self.output()
        wait(f"`{what}` from `{self.text}`", seen, limit)

    def stop(self):
        if self.p.poll() is None:
            os.killpg(self.p.pid, signal.SIGINT)
        try:
            rc = self.p.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.p.pid, signal.SIGKILL)
            self.p.wait()
            raise AssertionError(f"`{self.text}` did not stop on Ctrl-C:\n{self.output()[-3000:]}")
        return rc


def stop_all(*started):
    """Stops in order; every one must have exited cleanly."""
    codes = [s.stop() for s in started]
    for s, rc in zip(started, codes):
        assert rc == 0, f"`{s.text}` exited {rc} on Ctrl-C:\n{s.output()[-3000:]}"


def ports_free(*ports):
    for port in ports:
        with socket.socket() as s:
            assert s.connect_ex(("127.0.0.1", port)) != 0, (
                f"port {port} is taken: the documented commands use the default ports")


# ---------------------------------------------------------------------------------------------

def test_dmp_train_and_rollout():
    d = scratch("dmp")
    run(cmd("cargo run --release -- dmp train examples/data/paper_movement.csv --out model.json"), d)
    model = json.load(open(os.path.join(d, "model.json")))
    assert model["tau_s"] == 13.7, model["tau_s"]
    run(cmd("cargo run --release -- dmp rollout model.json --out rollout.csv"), d)
    rows = open(os.path.join(d, "rollout.csv")).read().splitlines()
    assert rows[0] == "t,x,y,z" and len(rows) == 13702, (rows[:2], len(rows))
    # The movement's end: 0.1 m along x and 0.3 m along y from its start.
    last = [float(v) for v in rows[-1].split(",")]
    assert abs(last[1] - -0.513819) < 0.002 and abs(last[2] - 0.3) < 0.002, last


def test_sim_scenarios():
    d = scratch("sim")
    run(cmd("cargo run --release -- sim --scenario repair --out out/repair"), d)
    summary = json.load(open(os.path.join(d, "out/repair/summary.json")))
    run(cmd("cargo run --release -- sim --scenario repair --out out/repair --friction 0"), d)
    frictionless = json.load(open(os.path.join(d, "out/repair/summary.json")))
    # Behaviour, not bookkeeping: with either friction the person's hold lengthens the run
    # beyond tau_s, the stiffness falls while they guide and is back at k_max at the end,
    # and residual friction makes the arm track its path less closely.
    for s in (summary, frictionless):
        f = s["figures"]
        assert f["finished"] == 1.0 and f["duration_s"] > 13.7 + 0.5, f
        assert f["k_min"] < 200.0 and f["k_final"] == 2000.0, f
    assert summary["figures"]["error_peak_mm"] != frictionless["figures"]["error_peak_mm"]
    assert glob.glob(os.path.join(d, "out/repair/*.png")), os.listdir(os.path.join(d, "out/repair"))


def test_sim_report_matches_the_page():
    # docs/reproduction.md's tables are the command's output, verbatim: a change of law or
    # model that moves a figure fails here until the page is regenerated.
    d = scratch("report")
    text = cmd("cargo run --release -- sim report")
    p = subprocess.run(["bash", "-c", text], cwd=d, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    out = p.stdout
    page = open(os.path.join(ROOT, "docs/reproduction.md")).read()
    begin, end = "<!-- phri sim report -->\n", "<!-- end of phri sim report -->"
    assert begin in page and end in page, "the markers of the generated block"
    shown = page[page.index(begin) + len(begin):page.index(end)]
    assert shown == out, "docs/reproduction.md differs from `phri sim report`:\n" + "".join(
        difflib.unified_diff(shown.splitlines(True), out.splitlines(True), "page", "command"))
    # And what the figures mean, checked against the targets for the default law.
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): [c.strip() for c in line.split("|")[1:-1]]
            for line in out.splitlines() if line.startswith("| robust") or line.startswith("| phase_stopping")}
    for friction in ("0 %", "5 %", "10 %"):
        r = rows[("robust", friction)]
        assert float(r[2].rstrip(" %")) < 3.0 and abs(float(r[3]) / 13.7 - 1) < 0.03, r
        assert abs(float(r[4]) / 1.5 - 1) < 0.03 and abs(float(r[5]) / 0.6 - 1) < 0.03, r
        assert abs(float(r[10]) / 13.7 - 1) < 0.03 and float(r[11]) < 1.0, r
        assert abs(float(r[12].rstrip(" %"))) < 3.0, r
        # Phase stopping cannot follow a faster user.
        assert float(rows[("phase_stopping", friction)][4]) < 1.0
    # The synchronization study (issue 31): the paper's law with the disturbance observer
    # meets the users' targets at every friction, from the trace's phase; the default law's
    # stop-and-go shows in its deviation.
    study = {tuple(c.strip() for c in line.split("|")[1:3]): [c.strip() for c in line.split("|")[1:-1]]
             for line in out.splitlines() if line.startswith("| `")}
    for friction in ("0 %", "5 %", "15 %"):
        r = study[("`synchronized + observer 1 Hz`", friction)]
        assert float(r[3].rstrip(" %")) < 3.0 and float(r[4].rstrip(" %")) <= 5.0, r
        assert float(r[5]) >= 0.3 and float(r[6].rstrip(" %")) == 0.0, r
    # With no friction the person pushes at most 1.5 times what the paper's law asks.
    paper = [float(f) for f in study[("`synchronized`", "0 %")][7].split(" / ")]
    forces = [float(f) for f in study[("`synchronized + observer 1 Hz`", "0 %")][7].split(" / ")]
    assert len(forces) == 7 and all(f <= 1.5 * p for f, p in zip(forces, paper)), (forces, paper)
    assert float(study[("`robust`", "5 %")][4].rstrip(" %")) > 20.0, "the default's stop-and-go"


def test_sim_sweep():
    d = scratch("sweep")
    out = run(cmd("cargo run --release -- sim sweep --out out/sweep"), d)
    assert "x real time per thread" in out, out
    with open(os.path.join(d, "out/sweep/sweep.csv")) as f:
        rows = list(csv.DictReader(f))
    # 2 laws x 3 frictions x 3 n_y, each autonomous and at 4 user ratios.
    assert len(rows) == 2 * 3 * 3 * 5, len(rows)
    auto = [r for r in rows if r["scenario"] == "autonomous" and r["law"] == "robust"]
    assert all(abs(float(r["duration_error_percent"])) < 3.0 for r in auto), auto
    assert os.path.getsize(os.path.join(d, "out/sweep/sweep.png")) > 10_000


def test_config_checks():
    d = scratch("config")
    # The compose configurations name the profile `phri zenoh init` generates.
    run(cmd("cargo run --release -- zenoh init zenoh"), d)
    for text in ["cargo run --release -- bridge --config config/bridge.toml --check",
                 "cargo run --release -- server --config config/server.toml --check",
                 "cargo run --release -- bridge --config config/compose/bridge.toml --check",
                 "cargo run --release -- server --config config/compose/server.toml --check"]:
        assert "configuration valid" in run(cmd(text), d)
    # A broken file is refused with the key named, and nothing starts.
    with open(os.path.join(d, "bad.toml"), "w") as f:
        f.write("[controller.stiffness]\nk_max = -1\n")
    p = subprocess.run(["bash", "-c", "cargo run --release -- bridge --config bad.toml --check"],
                       cwd=d, capture_output=True, text=True, timeout=300)
    assert p.returncode != 0 and "k_max" in p.stderr, p.stderr


def test_rest_reference_command():
    d = scratch("rest")
    os.makedirs(os.path.join(d, "docs"))
    run(cmd("cargo run --release -- server openapi --format markdown > docs/rest.md"), d)
    assert open(os.path.join(d, "docs/rest.md")).read() == open(os.path.join(ROOT, "docs/rest.md")).read()
    os.makedirs(os.path.join(d, "dashboard", "src"))
    run(cmd("cargo run --release -- server openapi --format typescript > dashboard/src/rest.ts"), d)
    rest = os.path.join("dashboard", "src", "rest.ts")
    assert open(os.path.join(d, rest)).read() == open(os.path.join(ROOT, rest)).read()


def test_up_as_the_readme_says():
    d = scratch("up")
    ports_free(8080, 7447)
    up = Started(cmd("cargo run --release"), d)
    try:
        # (The server's own start-up line also shows the address: wait for up's announcement.)
        up.wait_for("phri is up")
        # Announced only once the server answers and the bridge is alive: no waiting here.
        assert get("http://127.0.0.1:8080/api/health")
        robots = [r for r in get("http://127.0.0.1:8080/api/robots") if r["alive"]]
        assert robots and robots[0]["id"] == "lwr", robots
        assert b"phri dashboard" in get("http://127.0.0.1:8080/")
        token = open(os.path.join(d, "data", "token")).read().strip()
        assert token in up.output(), "the token is printed"
        # docs/topics.md's Python snippets, as shown, from where phri up runs (its identities
        # are in data/zenoh): the viewer's state as a peer, then the gains with the server's.
        text = open(os.path.join(ROOT, "docs/topics.md")).read()
        snippets = re.findall(r"```python\n(.*?)```", text, re.S)
        assert snippets[0].startswith(cmd("python: import json, zenoh")[len("python: "):])
        p = subprocess.run([sys.executable, "-c", snippets[0]], capture_output=True, text=True, timeout=120, cwd=d)
        assert p.returncode == 0, p.stderr
        lines = p.stdout.strip().splitlines()
        assert len(lines) == 1000, len(lines)
        k, tau, tank = (float(v) for v in lines[0].split())
        assert k >= 0 and tau >= 0 and tank >= 0  # idle: tau is 0
        assert snippets[1].startswith(cmd("python: import zenoh")[len("python: "):] + "\nwith zenoh.open(zenoh.Config.from_file(\"data/zenoh/server.json5\"))")
        p = subprocess.run([sys.executable, "-c", snippets[1]], capture_output=True, text=True, timeout=120, cwd=d)
        assert p.returncode == 0, p.stderr
        assert json.loads(p.stdout.strip().splitlines()[-1])["stiffness"]["k_max"] == 2000.0
        # docs/teleop.md's operator snippet, as shown: 20 N along +x for 1 s jogs the idle arm.
        text = open(os.path.join(ROOT, "docs/teleop.md")).read()
        snippet = re.search(r"```python\n(.*?)```", text, re.S).group(1)
        assert snippet.startswith(cmd("python: import json, time, zenoh")[len("python: "):])
        position = lambda: get("http://127.0.0.1:8080/api/robots/lwr")["state"]["p"]
        before = position()
        p = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, timeout=120, cwd=d)
        assert p.returncode == 0, p.stderr
        # Along +x (how far depends on how steadily this host let the snippet send).
        wait("the jog", lambda: position()[0] - before[0] > 0.01, 10)
    finally:
        stop_all(up)
    assert os.path.exists(os.path.join(d, "data", "phri.sqlite3"))


def test_server_bridge_and_topics_snippet():
    d = scratch("server")
    ports_free(8080, 7447)
    server = Started(cmd("cargo run --release -- server --config config/server.toml"), d)
    bridge = None
    try:
        server.wait_for("phri-server: http://127.0.0.1:8080")
        bridge = Started(cmd("cargo run --release -- bridge --config config/bridge.toml"), d)
        wait("the robot", lambda: [r for r in get("http://127.0.0.1:8080/api/robots") if r["alive"]])
    finally:
        stop_all(*([bridge] if bridge else []), server)
    assert "controlled stop" in bridge.output()


def test_up_with_fri_and_krc_sim():
    d = scratch("up-fri")
    ports_free(8080, 7447)
    up = Started(cmd("cargo run --release -- up --backend fri --fri-bind 127.0.0.1:49938 --krc-address 127.0.0.1"), d, env={"PHRI_TOKEN": "docs-test-token-0123456789"})
    krc = session = None
    try:
        up.wait_for("phri is up")
        krc = Started(cmd("cargo run --release -- krc-sim --remote 127.0.0.1:49938 --verbose"), d)
        base = "http://127.0.0.1:8080/api"
        token = "docs-test-token-0123456789"

        def stats():
            return ("the KRC's last statistics and hold-offs:\n" + "\n".join(krc.output().splitlines()[-12:])
                    + "\nphri up's last lines:\n" + "\n".join(up.output().splitlines()[-12:]))

        def robot():
            return get(f"{base}/robots/lwr")

        # The bridge keeps the wall clock: the host holding the simulator off alone (this shared
        # machine's vCPUs are taken away for tens of milliseconds now and then) is a silence its
        # watchdog counts, and 40 ms of it is a fault, idle or not. An operator resets it; so
        # does this test, whenever it sees one, and says so. Only such a fault is reset: the
        # faults arrive on the robot's events (a stock client of phri up's router, with the
        # viewer's identity phri up wrote), and any other kind fails the test.
        resets, faults = [], []
        import zenoh
        session = zenoh.open(zenoh.Config.from_file(os.path.join(d, "data", "zenoh", "viewer.json5")))
        session.declare_subscriber("phri/lwr/events", lambda s: (lambda e: faults.append(e["fault"])
                                   if e.get("event") == "faulted" else None)(json.loads(s.payload.to_bytes())))
        watchdog = ("missed_measurements", "link")

        def reset_a_watchdog_fault():
            seen = wait("the fault's event", lambda: faults[len(resets):], 30)
            assert all(f["kind"] in watchdog for f in seen), f"not the watchdog's fault: {seen}; {stats()}"
            resets.extend(seen)
            print(f"reset {len(resets)}: the bridge faulted ({seen})")
            post(f"{base}/robots/lwr/reset", token, {})

        def commanding():
            r = robot()
            if r["mode"] == "fault":
                reset_a_watchdog_fault()
                return False
            return r["mode"] == "idle" and (r.get("health") or {}).get("fri_state") == 2

        try:
            wait("the robot over FRI", lambda: [r for r in get(f"{base}/robots") if r["alive"]])
            # A cycle starts only once the KRC is in command mode (docs/safety.md). It enters it
            # at PERFECT quality: 99 of the last 100 answers, with a mean latency under half a
            # period. The simulated KRC runs in lockstep by default (docs/real-robot.md), so
            # however late this machine wakes either process, no answer is missed for it.
            wait("command mode", commanding, limit=180)
        except AssertionError as e:
            raise AssertionError(f"{e}; {stats()}") from None
        model = get(f"{base}/models")[0]
        # Such a fault during the move to the start ends it with no run; during the cycle, it
        # ends the cycle, and the shorter run is kept. Either way: reset, and start again, at
        # most five times. What the docs promise is that a cycle runs over FRI and its run is
        # stored with its model.
        mode = None
        for attempt in range(5):
            before = {r["id"] for r in get(f"{base}/runs")}
            try:
                post(f"{base}/robots/lwr/cycles", token, {"model_id": model["id"]})
            except urllib.error.HTTPError as e:
                # A fault between command mode and the start: refused, and says why.
                body = e.read().decode(errors="replace")
                assert e.code == 409, (e.code, body)
                mode = "refused: " + body
            else:
                mode = wait("the cycle running over FRI (or a fault)",
                            lambda: (lambda m: m if m in ("running", "fault") else None)(
                                robot()["mode"]), limit=120)
            if mode == "running":
                break
            print(f"attempt {attempt + 1}: {mode}")
            wait("command mode again", commanding, limit=180)
        assert mode == "running", f"five starts over FRI, the last: {mode}; {stats()}"
        # This cycle's run: complete, or ended by such a fault, and then the robot is in a
        # fault (until someone resets it).
        run_ = wait("the cycle's run", lambda: [r for r in get(f"{base}/runs") if r["id"] not in before],
                    limit=300)[0]
        assert run_["model_id"] == model["id"] and run_["samples"] > 0, run_
        if not run_["complete"]:
            assert robot()["mode"] == "fault", (robot(), stats())
            wait("the fault's event", lambda: faults[len(resets):], 30)
            assert all(f["kind"] in watchdog for f in faults), f"not the watchdog's fault: {faults}; {stats()}"
        print(f"the run: {run_['samples']} samples, complete: {run_['complete']}; {len(resets)} resets")
    finally:
        if session is not None:
            session.close()
        stop_all(*([krc] if krc else []), up)


def test_benchmarks_run_once():
    d = scratch("bench")
    # `-- --test`: criterion runs each benchmark once, to check it works, and measures nothing.
    out = run(cmd("cargo bench --workspace") + " -- --test", ROOT, timeout=1800)
    for name in ["control_tick", "sim_step_lwr4", "fri_decode_encode", "post_models_13_7s_n110"]:
        assert f"Testing {name}" in out, (name, out[-3000:])
    for text in ["cargo bench --workspace --bench control", "cargo bench --workspace --bench sim",
                 "cargo bench --workspace --bench fri", "cargo bench --workspace --bench api"]:
        out = run(cmd(text) + " -- --test", d, timeout=1200)
        assert "Success" in out, out[-2000:]


def test_latency_examples():
    d = scratch("latency")
    run(cmd("cargo build --release --workspace --examples"), d, timeout=1800)
    out = run(cmd("cargo build --release --workspace --examples && ./target/release/examples/loopback_latency"), ROOT)
    assert "p99" in out, out
    for text in ["./target/release/examples/loop_latency --seconds 60 --bare --load",
                 "./target/release/examples/loop_latency --seconds 60 --load",
                 "./target/release/examples/loop_latency --seconds 60"]:
        out = run(cmd(text), ROOT, **{"--seconds 60": "--seconds 2"})
        assert "p99" in out, out


def test_ws_load_bench():
    out = run(cmd("cargo build --release && .venv/bin/python scripts/bench_ws_load.py --seconds 30"), ROOT,
              **{"--seconds 30": "--seconds 3", ".venv/bin/python": sys.executable})
    messages = [int(m) for m in re.findall(r'"stream_messages": (\d+)', out)]
    assert len(messages) == 2 and messages[0] == 0 and messages[1] > 0, out[-2000:]


def test_dashboard_bench():
    # The measurement needs a browser: scripts/test installs Debian's chromium before the Python
    # tests. The fill is shortened from 31 s to 2 s; the figures are printed, not judged.
    out = run(cmd("cd dashboard && PHRI_BENCH_FILL_S=31 PHRI=../target/release/phri node tests/e2e.mjs"), ROOT,
              **{"PHRI_BENCH_FILL_S=31": "PHRI_BENCH_FILL_S=2"})
    assert re.search(r"^fps \d+\.\d; bridge period to page: p50 [\d.]+ ms", out, re.M), out[-2000:]
    assert "dashboard bench: 3 passed, 0 failed" in out, out[-2000:]


def test_binary_sizes_match_the_page():
    """The release binaries' sizes in docs/benchmarks.md are those scripts/setup built, to 15 %."""
    listed = {}
    for line in run(cmd("ls -l target/release/phri target/release/phri-bridge target/release/phri-server"),
                    ROOT).splitlines():
        fields = line.split()
        listed[os.path.basename(fields[-1])] = int(fields[4])
    page = open(os.path.join(ROOT, "docs", "benchmarks.md")).read()
    shown = {name: float(mb) for name, mb in re.findall(r"^\| `(phri[a-z-]*)` \| ([0-9.]+) MB \|$", page, re.M)}
    assert set(shown) == {"phri", "phri-bridge", "phri-server"}, shown
    for name, mb in shown.items():
        actual = listed[name] / 1e6
        assert abs(actual / mb - 1) < 0.15, f"docs/benchmarks.md says {name} is {mb} MB; it is {actual:.1f} MB"


def test_examples_of_the_method():
    """Each example prints a Markdown table; the page that shows the command shows that table,
    row for row."""
    for text, doc in [
            ("cargo build --release --workspace --examples && ./target/release/examples/smoothing_window",
             "docs/control.md"),
            ("cargo build --release --workspace --examples && ./target/release/examples/tau_sensitivity",
             "docs/reproduction.md")]:
        printed = [line.strip() for line in run(cmd(text), ROOT).splitlines() if line.startswith("|")]
        assert len(printed) > 2, f"`{text}` printed no table"
        page = [line.strip() for line in open(os.path.join(ROOT, doc)).read().splitlines()]
        start = page.index(printed[0]) if printed[0] in page else -1
        assert start >= 0, f"{doc} does not show the header `{printed[0]}` that `{text}` prints"
        shown_rows = page[start:start + len(printed)]
        assert shown_rows == printed, (
            f"{doc}:{start + 1}: the table differs from what `{text}` prints:\n"
            + "\n".join(difflib.unified_diff(shown_rows, printed, "page", "printed", lineterm="")))


def test_ros2_loop_figure():
    # docs/benchmarks.md's side by side of the loop with the ROS 2 face off and on, shortened:
    # both runs report, and with the face on a subscriber got its samples. The figures are
    # not judged.
    out = run(cmd("PHRI=target/release/phri .venv/bin/python scripts/ros2_loop.py --seconds 60"), ROOT,
              **{"--seconds 60": "--seconds 3"})
    runs = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert [r["ros2"] for r in runs] == [False, True], out
    assert runs[0]["ros2_samples"] == 0 and runs[1]["ros2_samples"] > 0, runs
    assert all(isinstance(r["missed_deadlines"], int) for r in runs), runs
