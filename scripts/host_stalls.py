#!/usr/bin/env python3
"""Emulates a virtual machine's host taking its CPUs away, to test the 1 kHz paths under it.

On every CPU a SCHED_FIFO 99 process sleeps a random 1 ms to GAP ms, then spins a random
0.5 ms to SPIN ms, until interrupted: every thread below priority 99 on that CPU, the bridge
and the simulated KRC included, is held off meanwhile, as when a hypervisor deschedules a
vCPU. Needs root (or CAP_SYS_NICE). Example, as docs/fri.md uses it:

    sudo scripts/host_stalls.py --spin-ms 12 --gap-ms 30 &
    cargo test --release --test bridge_fri --test krc_sim_udp
    kill %1
"""

import argparse
import os
import random
import signal
import sys
import time


def stall(cpu: int, spin_ms: float, gap_ms: float, seed: int) -> None:
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
    rng = random.Random(seed + cpu)
    while True:
        time.sleep(rng.uniform(1.0, gap_ms) / 1000.0)
        end = time.perf_counter() + rng.uniform(0.5, spin_ms) / 1000.0
        while time.perf_counter() < end:
            pass


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spin-ms", type=float, default=6.0, help="longest stall, ms (default 6)")
    parser.add_argument("--gap-ms", type=float, default=40.0, help="longest gap between stalls, ms (default 40)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random stalls (default 1)")
    args = parser.parse_args()
    if not (0.5 <= args.spin_ms <= 100.0):
        parser.error(f"--spin-ms {args.spin_ms} is outside [0.5, 100]")
    if not (1.0 <= args.gap_ms <= 10_000.0):
        parser.error(f"--gap-ms {args.gap_ms} is outside [1, 10000]")
    children = []
    for cpu in sorted(os.sched_getaffinity(0)):
        pid = os.fork()
        if pid == 0:
            try:
                stall(cpu, args.spin_ms, args.gap_ms, args.seed)
            except PermissionError:
                print("host_stalls: SCHED_FIFO needs root or CAP_SYS_NICE", file=sys.stderr)
                os._exit(1)
        children.append(pid)

    def stop(*_):
        for pid in children:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        sys.exit(0)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    pid, status = os.wait()
    stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
