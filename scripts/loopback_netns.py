"""Runs a command in this network namespace with its loopback interface up.

    unshare --net --map-root-user python3 scripts/loopback_netns.py [--veth] <command> [args...]

A fresh network namespace (`unshare --net`) has one interface, `lo`, and it is down; this
brings it up (the SIOCSIFFLAGS ioctl: no `ip` binary needed) and execs the command. Inside,
127.0.0.1 is the only address there is, so nothing the command starts (a Ray cluster, a DDS
peer) can send a packet anywhere else, and Ray's node address resolves to 127.0.0.1.

`--veth` adds a veth pair (`lt0` 10.254.0.1/24 and `lt1` 10.254.0.2/24, multicast on, both ends
in this namespace, IPv6 off, needs `ip` from iproute2): an interface like a robot's network card, whose
packet counters show whether a DDS participant sent anything beyond the loopback. The
command sees `LOCOTOUCH_NETNS_VETH=lt0,lt1`.
"""

from __future__ import annotations

import fcntl
import os
import socket
import struct
import sys

SIOCGIFFLAGS = 0x8913
SIOCSIFFLAGS = 0x8914
IFF_UP = 0x1


def loopback_up() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        request = struct.pack("16sH14s", b"lo", 0, bytes(14))
        flags = struct.unpack("16sH14s", fcntl.ioctl(s, SIOCGIFFLAGS, request))[1]
        fcntl.ioctl(s, SIOCSIFFLAGS, struct.pack("16sH14s", b"lo", flags | IFF_UP, bytes(14)))


def main() -> None:
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    names = [name for _, name in socket.if_nameindex()]
    if names != ["lo"]:
        sys.exit(f"not in a fresh network namespace (interfaces {names}): run under unshare --net")
    loopback_up()
    args = sys.argv[1:]
    if args[0] == "--veth":
        args = args[1:]
        import subprocess

        # No IPv6 on them: its router solicitations would move the counters on their own.
        for conf in ("default", "all"):
            with open(f"/proc/sys/net/ipv6/conf/{conf}/disable_ipv6", "w") as f:
                f.write("1")
        for cmd in (
            "link add lt0 type veth peer name lt1",
            "addr add 10.254.0.1/24 dev lt0",
            "addr add 10.254.0.2/24 dev lt1",
            "link set lt0 up",
            "link set lt1 up",
        ):
            subprocess.run(["ip", *cmd.split()], check=True)
        os.environ["LOCOTOUCH_NETNS_VETH"] = "lt0,lt1"
    os.execvp(args[0], args)


if __name__ == "__main__":
    main()
