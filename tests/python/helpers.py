"""What the Python tests share: free ports, waiting for a condition, plain REST calls."""
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.request


def free_port():
    """A TCP port free on loopback now (bound and released)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


# The least time any wait allows: a wait is for an event, and only a defect, never a loaded
# host's scheduling, may exhaust it (docs/testing.md). A shorter `limit` is raised to it.
LEAST_WAIT_S = 30.0


def wait(what, f, limit=60.0):
    """f()'s first truthy value within `limit` seconds (at least LEAST_WAIT_S); connection
    errors count as not yet."""
    end = time.monotonic() + max(limit, LEAST_WAIT_S)
    while time.monotonic() < end:
        try:
            v = f()
            if v:
                return v
        except OSError:
            pass
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def zget(session, key, payload=None, timeout=3.0):
    """The replies to a Zenoh query, asked again while it ends at once with none.

    A zenoh 1.10 client's query can end with no reply without ever leaving the session when
    its table of queryables is stale for a moment (eclipse-zenoh/zenoh#2767); the server's
    queries do the same (server/src/robots.rs `query_with`). A query that nobody may answer
    (an ACL's denial) ends with none after `timeout` either way."""
    end = time.monotonic() + timeout
    while True:
        left = end - time.monotonic()
        kw = {"timeout": max(left, 0.05)}
        if payload is not None:
            kw["payload"] = payload
        replies = list(session.get(key, **kw))
        if replies or time.monotonic() + 0.05 >= end:
            return replies
        time.sleep(0.05)


def get(url, token=None):
    """GET `url`: the decoded JSON, or the raw bytes of another content type."""
    req = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"} if token else {})
    with urllib.request.urlopen(req, timeout=10) as r:
        body = r.read()
        return json.loads(body) if r.headers.get_content_type() == "application/json" else body


def post(url, token, body):
    """POST `body` as JSON with the bearer token; the decoded answer (None if empty)."""
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST", headers={
        "Authorization": f"Bearer {token}", "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read() or b"null")


ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def router_command(config):
    """The standalone router docker-compose runs (`zenohd -c config`), as a command.

    By default `phri zenoh router -c config`: the workspace's own zenoh 1.10.2 (the release
    zenohd is built from, with the transports the profiles use) opening the same configuration
    in router mode, which is all zenohd does when the file loads no plugin. $PHRI_ZENOHD names
    a zenohd binary to run instead (docs/testing.md)."""
    zenohd = os.environ.get("PHRI_ZENOHD")
    if zenohd:
        return [zenohd, "-c", config]
    return [os.environ["PHRI"], "zenoh", "router", "-c", config]


def start_router(config, log_path):
    """The standalone router from `config` (router_command), logging to log_path."""
    log = open(log_path, "w")
    p = subprocess.Popen(router_command(config), stdout=log, stderr=subprocess.STDOUT)
    p.log_path = log_path
    return p


def received(session, key, publisher, marker_key, action):
    """What a subscriber to `key` on `session` gets from what action() puts through
    `publisher`'s session.

    The marker makes it a matter of order, not of time: `publisher` puts on `marker_key` (a
    key it may publish and `session` may receive) until one arrives, so the routes are in
    place; then action(), then one more marker. Zenoh forwards one session's messages in
    order, so once the last marker is here, whatever action() put that could arrive has."""
    got, marks = [], []
    subs = [session.declare_subscriber(key, lambda s: got.append(s.payload.to_string())),
            session.declare_subscriber(marker_key, lambda s: marks.append(s.payload.to_string()))]
    wait(f"the route from the publisher to {marker_key}",
         lambda: publisher.put(marker_key, "route") or time.sleep(0.1) or marks, 30)
    action()
    publisher.put(marker_key, "after")
    wait("the marker after the action", lambda: "after" in marks, 30)
    for sub in subs:
        sub.undeclare()
    return got
