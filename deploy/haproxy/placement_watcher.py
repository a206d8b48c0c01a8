#!/usr/bin/env python3
"""Applies deltamap's placement (map -> group, kept in etcd) to HAProxy.

Keys ``{prefix}{map}`` with the group as value (``etcdctl put
/deltamap/placement/nordland g1``) become entries of HAProxy's placement map
(``map(...)`` in deploy/haproxy/haproxy.cfg) through the runtime API: no
reload, and routing changes within milliseconds of the put. At start, and
whenever the watch breaks, the whole prefix is read and HAProxy's map made
equal to it (entries added, changed and removed); then the watch applies
each change. The map file is rewritten too (atomically), so an HAProxy
restart starts from the latest placement. If etcd is down, HAProxy keeps
routing with the last placement it has.

Only the Python 3 standard library: etcd's JSON gateway (v3 API, etcd 3.4)
and HAProxy's stats socket.

    placement_watcher.py --etcd http://127.0.0.1:2379 --socket /run/haproxy/admin.sock \\
        --map-file /etc/haproxy/placement.map [--prefix /deltamap/placement/] [--once | --file-only]
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import re
import socket
import sys
import tempfile
import time
import urllib.error
import urllib.request
from typing import Dict, Iterator, Optional, Tuple

# Map and group names as deltamap allows them (api::CheckName).
NAME = re.compile(r"^[A-Za-z0-9_.-]{1,128}$")


def log(msg: str, **fields: object) -> None:
    fields.update({"ts": round(time.time(), 3), "msg": msg})
    print(json.dumps(fields, sort_keys=True), flush=True)


def b64(s: str) -> str:
    return base64.b64encode(s.encode()).decode()


def unb64(s: str) -> str:
    return base64.b64decode(s).decode()


def prefix_end(prefix: str) -> str:
    """The smallest key after every key starting with prefix (etcd's range_end)."""
    return prefix[:-1] + chr(ord(prefix[-1]) + 1)


class Etcd:
    """The two calls of etcd's v3 JSON gateway this needs."""

    def __init__(self, url: str, prefix: str, timeout: float = 5.0) -> None:
        self.url = url.rstrip("/")
        self.prefix = prefix
        self.timeout = timeout

    def _post(self, path: str, body: dict, timeout: Optional[float]):
        req = urllib.request.Request(self.url + path, data=json.dumps(body).encode(),
                                     headers={"Content-Type": "application/json"}, method="POST")
        return urllib.request.urlopen(req, timeout=timeout)

    def placement(self) -> Tuple[Dict[str, str], int]:
        """Every placement entry and the store revision it was read at."""
        with self._post("/v3/kv/range", {"key": b64(self.prefix), "range_end": b64(prefix_end(self.prefix))},
                        self.timeout) as r:
            data = json.load(r)
        out = {}
        for kv in data.get("kvs", []):
            out[unb64(kv["key"])[len(self.prefix):]] = unb64(kv.get("value", ""))
        return out, int(data["header"]["revision"])

    def watch(self, start_revision: int) -> Iterator[Tuple[str, str, Optional[str]]]:
        """(event type, map, group or None) for each change from start_revision on."""
        body = {"create_request": {"key": b64(self.prefix), "range_end": b64(prefix_end(self.prefix)),
                                   "start_revision": start_revision}}
        with self._post("/v3/watch", body, None) as r:
            for line in r:  # one JSON object per line, as etcd sends them
                if not line.strip():
                    continue
                result = json.loads(line).get("result", {})
                if result.get("canceled"):
                    raise RuntimeError("etcd cancelled the watch: %s" % result.get("cancel_reason", ""))
                for ev in result.get("events", []):
                    kv = ev["kv"]
                    name = unb64(kv["key"])[len(self.prefix):]
                    if ev.get("type") == "DELETE":
                        yield "DELETE", name, None
                    else:
                        yield "PUT", name, unb64(kv.get("value", ""))


class HAProxyMap:
    """One map of HAProxy's runtime API, by the file name the config uses."""

    def __init__(self, socket_path: str, map_file: str) -> None:
        self.socket_path = socket_path
        self.map_file = map_file

    def command(self, cmd: str) -> str:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(5)
            s.connect(self.socket_path)
            s.sendall(cmd.encode() + b"\n")
            chunks = []
            while True:
                b = s.recv(65536)
                if not b:
                    break
                chunks.append(b)
        return b"".join(chunks).decode(errors="replace")

    def entries(self) -> Dict[str, str]:
        out = {}
        for line in self.command("show map " + self.map_file).splitlines():
            parts = line.split()
            if len(parts) == 3:  # "0x55d... key value"
                out[parts[1]] = parts[2]
        return out

    def groups(self) -> set:
        """The groups this HAProxy has a backend for (group_{name})."""
        names = self.command("show backend").split()
        return {n[len("group_"):] for n in names if n.startswith("group_")}

    def put(self, key: str, value: str) -> None:
        r = self.command("set map %s %s %s" % (self.map_file, key, value))
        if "not found" in r.lower():
            r = self.command("add map %s %s %s" % (self.map_file, key, value))
        if r.strip():
            raise RuntimeError("HAProxy refused %s -> %s: %s" % (key, value, r.strip()))

    def delete(self, key: str) -> None:
        r = self.command("del map %s %s" % (self.map_file, key))
        if r.strip() and "not found" not in r.lower():
            raise RuntimeError("HAProxy refused to remove %s: %s" % (key, r.strip()))


def valid(name: str, group: Optional[str], groups: Optional[set] = None) -> bool:
    """A map and group name deltamap allows, and a group this HAProxy knows:
    a placement on an unknown group would route the map's requests nowhere."""
    if not NAME.match(name) or (group is not None and not NAME.match(group)):
        return False
    return group is None or groups is None or group in groups


def write_file(path: str, placement: Dict[str, str]) -> None:
    """The map file HAProxy loads at start: one "map group" line per map."""
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".placement.")
    with os.fdopen(fd, "w") as f:
        for name in sorted(placement):
            f.write("%s %s\n" % (name, placement[name]))
    os.chmod(tmp, 0o644)  # HAProxy may run as another user
    os.replace(tmp, path)


def sync(etcd: Etcd, hap: HAProxyMap, write: bool) -> Tuple[Dict[str, str], int]:
    """Makes HAProxy's map equal to etcd's placement; returns it and its revision."""
    want, rev = etcd.placement()
    groups = hap.groups()
    for name, group in sorted(want.items()):
        if not valid(name, group, groups):
            log("ignored a placement entry: bad name or a group without a backend", map=name, group=group)
    want = {k: v for k, v in want.items() if valid(k, v, groups)}
    have = hap.entries()
    for name, group in want.items():
        if have.get(name) != group:
            hap.put(name, group)
    for name in have:
        if name not in want:
            hap.delete(name)
    if write:
        write_file(hap.map_file, want)
    log("placement synced", maps=len(want), revision=rev)
    return want, rev


def follow(etcd: Etcd, hap: HAProxyMap, write: bool) -> None:
    placement, rev = sync(etcd, hap, write)
    groups = hap.groups()
    for kind, name, group in etcd.watch(rev + 1):
        if not valid(name, group, groups):
            log("ignored a placement entry: bad name or a group without a backend", map=name, group=group)
            continue
        if kind == "DELETE":
            hap.delete(name)
            placement.pop(name, None)
        else:
            hap.put(name, group or "")
            placement[name] = group or ""
        if write:
            write_file(hap.map_file, placement)
        log("placement changed", event=kind, map=name, group=group)


def main(argv: Optional[list] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--etcd", default="http://127.0.0.1:2379", help="etcd client URL")
    p.add_argument("--prefix", default="/deltamap/placement/", help="placement keys: PREFIX + map name")
    p.add_argument("--socket", required=True, help="HAProxy's stats socket (level admin)")
    p.add_argument("--map-file", required=True, help="the placement map file as haproxy.cfg names it")
    p.add_argument("--no-write-file", action="store_true", help="do not rewrite the map file")
    p.add_argument("--once", action="store_true", help="sync once and exit")
    p.add_argument("--file-only", action="store_true",
                   help="only write the map file from etcd and exit (before HAProxy starts, e.g. an init container)")
    p.add_argument("--retry", type=float, default=1.0, help="seconds between attempts while etcd or HAProxy is down")
    a = p.parse_args(argv)
    etcd, hap = Etcd(a.etcd, a.prefix), HAProxyMap(a.socket, a.map_file)
    if a.file_only:
        placement, rev = etcd.placement()
        write_file(a.map_file, {k: v for k, v in placement.items() if valid(k, v)})
        log("placement file written", maps=len(placement), revision=rev)
        return 0
    if a.once:
        sync(etcd, hap, not a.no_write_file)
        return 0
    while True:
        try:
            follow(etcd, hap, not a.no_write_file)
            log("the watch ended; reading the placement again")
        except (OSError, urllib.error.URLError, RuntimeError, ValueError, KeyError) as e:
            log("placement not applied; retrying", error=str(e), retry_s=a.retry)
            time.sleep(a.retry)


if __name__ == "__main__":
    sys.exit(main())
