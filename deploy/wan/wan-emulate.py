#!/usr/bin/env python3
"""A userspace stand-in for `tc netem` on kernels built without sch_netem (this CI's VMs).

Run inside a network namespace (e.g. `nsenter --net=/proc/<pid>/ns/net`), it delays every
packet *arriving* on one interface by a normally distributed time and drops a fraction of them,
like `netem delay D J distribution normal loss L` on the sending side would. How: policy routing
sends the TCP packets arriving on DEV into a TUN device (the `local` rule is moved behind ours so that even
packets for this host take that detour); this program reads each packet, holds it until it is
due (or drops it) and writes it back into the TUN device, whence the kernel delivers it as usual.
Unlike netem with jitter, packets keep their order (a link's queue is FIFO; netem's reordering
makes TCP hold back every later segment and is not what WAN jitter does), unless --reorder. SIGTERM restores the routing and prints what it
did as one JSON line.

  wan-emulate.py --dev eth1 --delay-ms 40 --jitter-ms 5 --loss 0.005
"""

import argparse
import fcntl
import gc
import heapq
import json
import os
import random
import select
import signal
import struct
import subprocess
import sys
import time

TUNSETIFF = 0x400454CA
IFF_TUN = 0x0001
IFF_NO_PI = 0x1000


def sh(*cmd, check=True):
    return subprocess.run(cmd, check=check, capture_output=True, text=True)


def sysctl(path, value):
    with open(f"/proc/sys/{path}", "w") as f:
        f.write(value)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dev", required=True, help="interface whose arriving packets are shaped")
    p.add_argument("--delay-ms", type=float, default=40.0)
    p.add_argument("--jitter-ms", type=float, default=5.0)
    p.add_argument("--loss", type=float, default=0.0, help="fraction dropped, e.g. 0.005")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--reorder", action="store_true",
                   help="let a packet overtake an earlier one (netem's behaviour with jitter)")
    p.add_argument("--tun", default="wanemu0")
    p.add_argument("--table", type=int, default=117)
    args = p.parse_args()
    rng = random.Random(args.seed)
    # The emulator is the network: a machine busy with the mesh must not deschedule it, or every
    # packet through it waits (measured without this: forwarded up to 92 ms after due on this
    # 2-core VM). Real-time scheduling where allowed, and no garbage-collector pauses (the loop
    # makes no reference cycles).
    gc.disable()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
        scheduling = "SCHED_FIFO 50"
    except (AttributeError, PermissionError, OSError) as err:
        scheduling = f"default ({err})"

    fd = os.open("/dev/net/tun", os.O_RDWR)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", args.tun.encode(), IFF_TUN | IFF_NO_PI))
    sh("ip", "link", "set", args.tun, "up")
    sh("ip", "route", "replace", "default", "dev", args.tun, "table", str(args.table))
    # TCP only: ARP's own route lookup (is the asked address ours?) would otherwise be sent to
    # the TUN device as well, the host would stop answering ARP on DEV, and no new connection
    # could be opened across the shaped link once the neighbour entries aged out.
    sh("ip", "rule", "add", "pref", "100", "iif", args.dev, "ipproto", "tcp", "lookup", str(args.table))
    sh("ip", "rule", "add", "pref", "200", "lookup", "local")
    sh("ip", "rule", "del", "pref", "0", "lookup", "local")
    sysctl("net/ipv4/ip_forward", "1")
    # Early demux hands packets of established sockets their cached (local) route before policy
    # routing runs: without turning it off, nothing of a connection already open is shaped.
    sysctl("net/ipv4/tcp_early_demux", "0")
    sysctl("net/ipv4/udp_early_demux", "0")
    for dev in ("all", "default", args.dev, args.tun):
        sysctl(f"net/ipv4/conf/{dev}/rp_filter", "0")

    stats = {"dev": args.dev, "scheduling": scheduling, "received": 0, "dropped": 0, "forwarded": 0, "delay_ms_sum": 0.0,
             "late_ms_max": 0.0, "late_over_5ms": 0}
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    signal.signal(signal.SIGINT, lambda *_: stopping.append(1))
    print(json.dumps({"ready": args.dev, "scheduling": scheduling}), flush=True)

    queue = []  # (due, seq, packet)
    seq = 0
    last_due = 0.0
    while not stopping:
        now = time.monotonic()
        timeout = max(0.0, queue[0][0] - now) if queue else 0.2
        try:
            readable, _, _ = select.select([fd], [], [], timeout)
        except InterruptedError:
            continue
        now = time.monotonic()
        if readable:
            packet = os.read(fd, 65535)
            stats["received"] += 1
            if rng.random() < args.loss:
                stats["dropped"] += 1
            else:
                delay = max(0.0, rng.gauss(args.delay_ms, args.jitter_ms)) / 1000.0
                due = now + delay
                if not args.reorder:
                    # A link's queue is FIFO: a packet never overtakes the one before it.
                    due = max(due, last_due)
                last_due = due
                stats["delay_ms_sum"] += (due - now) * 1000.0
                seq += 1
                heapq.heappush(queue, (due, seq, packet))
        while queue and queue[0][0] <= now:
            due, _, packet = heapq.heappop(queue)
            os.write(fd, packet)
            stats["forwarded"] += 1
            # How late this emulator itself was (a loaded machine descheduling it): every
            # packet behind is held up as well, on every connection through it.
            late_ms = (now - due) * 1000.0
            stats["late_ms_max"] = round(max(stats["late_ms_max"], late_ms), 1)
            if late_ms > 5.0:
                stats["late_over_5ms"] += 1

    sh("ip", "rule", "add", "pref", "0", "lookup", "local", check=False)
    sh("ip", "rule", "del", "pref", "200", "lookup", "local", check=False)
    sh("ip", "rule", "del", "pref", "100", check=False)
    os.close(fd)
    kept = stats["received"] - stats["dropped"]
    stats["delay_ms_mean"] = round(stats["delay_ms_sum"] / kept, 2) if kept else 0.0
    del stats["delay_ms_sum"]
    print(json.dumps(stats), flush=True)


if __name__ == "__main__":
    sys.exit(main())
