"""Two "hosts" on one machine for multi-host tests: network namespaces joined by a veth pair.

    with TwoHosts() as hosts:            # skips the test where namespaces cannot be made (not root)
        g.start(..., prefix=hosts.a.exec)  # a node on host A
        hosts.cut()                       # the link goes down (a network partition), hosts.restore() brings it up

Each namespace has loopback and one end of the veth with a link-local address (169.254.<n>.1 and .2) and a
multicast route, so DDS discovery (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) finds the other host over the
link only. tc netem is not available here; ``ip link set ... down`` is the cut.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass

import pytest


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=10)


@dataclass(frozen=True)
class Host:
    namespace: str
    interface: str
    address: str

    @property
    def exec(self) -> list[str]:
        return ["ip", "netns", "exec", self.namespace]


class TwoHosts:
    def __init__(self) -> None:
        tag = f"{os.getpid() % 100000}"
        subnet = 1 + os.getpid() % 250
        self.a = Host(f"krl_a{tag}", f"kra{tag}", f"169.254.{subnet}.1")
        self.b = Host(f"krl_b{tag}", f"krb{tag}", f"169.254.{subnet}.2")

    def __enter__(self) -> TwoHosts:
        if os.geteuid() != 0:
            pytest.skip("two hosts need network namespaces, which need root (CI runs as root)")
        try:
            for host in (self.a, self.b):
                _ip("netns", "add", host.namespace)
            _ip("link", "add", self.a.interface, "type", "veth", "peer", "name", self.b.interface)
            for host in (self.a, self.b):
                _ip("link", "set", host.interface, "netns", host.namespace)
                inside = ["-n", host.namespace]
                _ip(*inside, "link", "set", "lo", "up")
                _ip(*inside, "addr", "add", f"{host.address}/24", "dev", host.interface)
                _ip(*inside, "link", "set", host.interface, "up")
                _ip(*inside, "route", "add", "224.0.0.0/4", "dev", host.interface)
        except (OSError, subprocess.CalledProcessError) as error:
            self.__exit__()
            detail = getattr(error, "stderr", "") or error
            pytest.skip(f"network namespaces cannot be made here: {str(detail).strip()}")
        return self

    def cut(self) -> None:
        _ip("-n", self.a.namespace, "link", "set", self.a.interface, "down")

    def restore(self) -> None:
        _ip("-n", self.a.namespace, "link", "set", self.a.interface, "up")
        _ip("-n", self.a.namespace, "route", "replace", "224.0.0.0/4", "dev", self.a.interface)

    def __exit__(self, *exc: object) -> None:
        for host in (self.a, self.b):  # deleting a namespace deletes its end of the veth, and so the pair
            _ip("netns", "delete", host.namespace, check=False)
