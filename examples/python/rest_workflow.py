#!/usr/bin/env python3
"""The paper's workflow over REST, standard library only: upload a demonstration, train a
DMP, run a cycle on the robot, retrain from the executed path, and download the run's MCAP.

    python examples/python/rest_workflow.py --token <token>     # against `phri up`
    PHRI_TOKEN=<token> python examples/python/rest_workflow.py --server http://host:8080

The demonstration is a 3 s move from wherever the robot is; docs/server.md has every call.
"""
import argparse
import json
import os
import sys
import time
import urllib.error
import urllib.request


class Api:
    def __init__(self, server, token):
        self.base, self.token = server.rstrip("/") + "/api", token

    def call(self, method, path, body=None, content_type="application/json", raw=False):
        headers = {"Authorization": f"Bearer {self.token}"}
        data = None
        if body is not None:
            data = body.encode() if isinstance(body, str) else json.dumps(body).encode()
            headers["Content-Type"] = content_type
        req = urllib.request.Request(self.base + path, data=data, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                payload = r.read()
                return payload if raw else json.loads(payload or b"null")
        except urllib.error.HTTPError as e:
            problem = json.loads(e.read() or b"{}")
            sys.exit(f"{method} {path}: {e.code} {problem.get('detail')} ({problem.get('field')})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--server", default="http://127.0.0.1:8080")
    ap.add_argument("--token", default=os.environ.get("PHRI_TOKEN", ""))
    ap.add_argument("--robot", default="lwr")
    ap.add_argument("--out", default="run.mcap", help="where to write the run's MCAP file")
    args = ap.parse_args()
    api = Api(args.server, args.token)

    x, y, z = api.call("GET", f"/robots/{args.robot}")["state"]["p"]
    lines = ["t,x,y,z"]
    for i in range(3001):
        s = i / 3000
        h = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
        lines.append(f"{i / 1000},{x},{y + 0.12 * h},{z - 0.05 * h}")
    demo = api.call("POST", "/demonstrations?name=rest-example", "\n".join(lines) + "\n", "text/csv")
    print(f"demonstration {demo['id']}: {demo['samples']} samples, {demo['duration']} s")
    model = api.call("POST", "/models", {"demonstration_id": demo["id"]})
    print(f"model {model['id']} (version {model['version']}): rms error {model['rms_error']:.2e} m")

    def cycle(model_id):
        before = len(api.call("GET", "/runs"))
        api.call("POST", f"/robots/{args.robot}/cycles", {"model_id": model_id})
        while len(runs := api.call("GET", "/runs")) == before:
            time.sleep(0.2)
        run = runs[-1]
        print(f"run {run['id']} (cycle {run['cycle']}): {run['duration']:.2f} s, final tau "
              f"{run['final_tau']:.2f} s, min k {run['min_k']:.0f} N/m, intervened {run['intervened']}")
        return run

    run = cycle(model["id"])
    retrained = api.call("POST", f"/runs/{run['id']}/retrain")
    print(f"model {retrained['id']} (version {retrained['version']}) learnt from run {run['id']}, "
          f"tau_s {retrained['tau_s']:.2f} s")
    with open(args.out, "wb") as f:
        f.write(api.call("GET", f"/runs/{run['id']}/mcap", raw=True))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
