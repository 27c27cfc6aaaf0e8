"""What the Python tests share: free ports and waiting for a condition."""
import socket
import time


def free_port():
    """A TCP port free on loopback now (bound and released)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def wait(what, f, limit=60.0):
    """f()'s first truthy value within `limit` seconds; connection errors count as not yet."""
    end = time.time() + limit
    while time.time() < end:
        try:
            v = f()
            if v:
                return v
        except OSError:
            pass
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")
