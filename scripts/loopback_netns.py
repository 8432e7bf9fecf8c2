"""Runs a command in this network namespace with its loopback interface up.

    unshare --net --map-root-user python3 scripts/loopback_netns.py <command> [args...]

A fresh network namespace (`unshare --net`) has one interface, `lo`, and it is down; this
brings it up (the SIOCSIFFLAGS ioctl: no `ip` binary needed) and execs the command. Inside,
127.0.0.1 is the only address there is, so nothing the command starts (a Ray cluster, a DDS
peer) can send a packet anywhere else, and Ray's node address resolves to 127.0.0.1.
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
    os.execvp(sys.argv[1], sys.argv[1:])


if __name__ == "__main__":
    main()
