"""Network namespaces joined by veth links and a bridge, for multi-host tests (root + iproute2).

THE WORKPLACE RULE: only loopback 127.0.0.0/8 may be a network target, so every host gets an address
inside 127.0.0.0/8 on its veth (default 127.77.<k>.x/24, one /24 per test run) and
``net.ipv4.conf.*.route_localnet=1`` in its namespace.  Each namespace's ``lo`` keeps only
127.0.0.1/32, so the kernel does not treat the whole 127/8 as local there and routes the /24 out of
the veth.  The bridge lives in a namespace of its own (a "switch"), so nothing is added to or routed in
the host's own namespace.

Usage::

    with NetnsLab(3) as lab:             # raises NetnsUnavailable with the reason if it cannot
        lab.hosts[0].addr                 # "127.77.k.1"
        lab.popen(0, [...], env=...)      # a process inside host 0's namespace
        lab.link(1, up=False)             # cut host 1's link (its veth end in the switch)
"""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from dataclasses import dataclass
from typing import Any


class NetnsUnavailable(RuntimeError):
    """Network namespaces cannot be made here (not root, no iproute2, no CAP_NET_ADMIN, ...)."""


def _run(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(args), check=check, capture_output=True, text=True, timeout=20)


def why_unavailable() -> str | None:
    """None when namespaces can be made, else the reason (for a skip message)."""
    if os.name != "posix" or not hasattr(os, "geteuid"):
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "network namespaces need root (run the test as root)"
    if shutil.which("ip") is None:
        return "iproute2 ('ip') is not installed"
    name = "tuprobe" + uuid.uuid4().hex[:6]
    try:
        r = _run("ip", "netns", "add", name, check=False)
        if r.returncode != 0:
            return f"'ip netns add' failed: {r.stderr.strip() or r.returncode}"
        r = _run("ip", "link", "add", name + "a", "type", "veth", "peer", "name", name + "b", check=False)
        if r.returncode != 0:
            return f"cannot create veth links: {r.stderr.strip() or r.returncode}"
        _run("ip", "link", "del", name + "a", check=False)
        r = _run("ip", "netns", "exec", name, "sysctl", "-qw", "net.ipv4.conf.all.route_localnet=1", check=False)
        if r.returncode != 0:
            return f"cannot set route_localnet in a namespace: {r.stderr.strip() or r.returncode}"
    finally:
        _run("ip", "link", "del", name + "a", check=False)
        _run("ip", "netns", "del", name, check=False)
    return None


@dataclass
class Host:
    index: int
    netns: str
    veth: str  # the interface inside the host's namespace
    port: str  # its peer, in the switch namespace
    addr: str


class NetnsLab:
    """``n`` hosts, each in its own namespace, one veth each to a bridge in a switch namespace."""

    def __init__(self, n: int, prefix: str | None = None) -> None:
        self.n = n
        tag = uuid.uuid4().hex[:5]
        self.tag = tag
        third = int(tag, 16) % 200 + 20
        self.prefix = prefix or f"127.77.{third}"
        self.switch = f"tusw{tag}"
        self.hosts = [Host(i, f"tuh{tag}{i}", f"tue{tag}{i}", f"tup{tag}{i}", f"{self.prefix}.{i + 1}")
                      for i in range(n)]
        self._made: list[str] = []

    # -- set-up and clean-up -----------------------------------------------------------------------------
    def __enter__(self) -> NetnsLab:
        reason = why_unavailable()
        if reason:
            raise NetnsUnavailable(reason)
        try:
            self._build()
        except subprocess.CalledProcessError as exc:
            self.cleanup()
            raise NetnsUnavailable(f"{' '.join(exc.cmd)}: {exc.stderr.strip()}") from None
        except BaseException:
            self.cleanup()
            raise
        return self

    def __exit__(self, *exc: Any) -> None:
        self.cleanup()

    def ns(self, netns: str, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        return _run("ip", "netns", "exec", netns, *args, check=check)

    def _build(self) -> None:
        _run("ip", "netns", "add", self.switch)
        self._made.append(self.switch)
        self.ns(self.switch, "ip", "link", "set", "lo", "up")
        self.ns(self.switch, "ip", "link", "add", "br0", "type", "bridge")
        self.ns(self.switch, "ip", "link", "set", "br0", "up")
        for h in self.hosts:
            _run("ip", "netns", "add", h.netns)
            self._made.append(h.netns)
            _run("ip", "link", "add", h.veth, "netns", h.netns, "type", "veth", "peer", "name", h.port,
                 "netns", self.switch)
            self.ns(self.switch, "ip", "link", "set", h.port, "master", "br0")
            self.ns(self.switch, "ip", "link", "set", h.port, "up")
            # loopback keeps 127.0.0.1 only, so 127.77.x.0/24 is not "local" and goes out of the veth
            self.ns(h.netns, "ip", "link", "set", "lo", "up")
            self.ns(h.netns, "ip", "addr", "del", "127.0.0.1/8", "dev", "lo", check=False)
            self.ns(h.netns, "ip", "addr", "add", "127.0.0.1/32", "dev", "lo", check=False)
            for conf in ("all", "default", h.veth, "lo"):
                self.ns(h.netns, "sysctl", "-qw", f"net.ipv4.conf.{conf}.route_localnet=1")
            self.ns(h.netns, "ip", "addr", "add", f"{h.addr}/24", "dev", h.veth)
            self.ns(h.netns, "ip", "link", "set", h.veth, "up")

    def cleanup(self) -> None:
        """Delete every namespace this lab made (their veths and the bridge go with them)."""
        for name in reversed(self._made):
            _run("ip", "netns", "del", name, check=False)
        self._made.clear()

    # -- use ----------------------------------------------------------------------------------------------
    def link(self, i: int, up: bool) -> None:
        """Cut (``up=False``) or restore host ``i``'s link: its port on the bridge goes down / up."""
        state = "up" if up else "down"
        self.ns(self.switch, "ip", "link", "set", self.hosts[i].port, state)
        self.ns(self.hosts[i].netns, "ip", "link", "set", self.hosts[i].veth, state)

    def popen(self, i: int, argv: list[str], **kw: Any) -> subprocess.Popen[Any]:
        return subprocess.Popen(["ip", "netns", "exec", self.hosts[i].netns, *argv], **kw)

    def cyclone_config(self, i: int) -> str:
        """Cyclone XML for host ``i``: its veth only, no multicast, unicast peers = every host's address."""
        h = self.hosts[i]
        peers = "\n".join(f'        <Peer Address="{o.addr}"/>' for o in self.hosts)
        return f"""<?xml version="1.0" encoding="UTF-8" ?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="{h.veth}" multicast="false"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <DontRoute>false</DontRoute>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
      <Peers>
{peers}
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"""
