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

Guards: a sync that would unplace more than ``--max-unplace`` of the placed
maps (default 0.5), or every one, is refused and retried, so an etcd that
comes back empty or half-restored does not unroute the fleet (a deliberate
mass removal goes through the watch, one delete at a time, or with a larger
``--max-unplace``); ``--file-only`` keeps the last map file when etcd cannot
be reached, so HAProxy starts with the last placement.

Writers: replica groups elect their writer in etcd
(``/deltamap/groups/{group}/writer``, docs/scaling.md). Every
``--writer-every`` seconds the watcher reads those keys and points each
``writer_{group}`` backend's one server at the elected writer (``set server
... addr``), so writes follow a failover without a reload.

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
import threading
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


class Refused(RuntimeError):
    """A sync the guard would not apply."""


def sync(etcd: Etcd, hap: HAProxyMap, write: bool, max_unplace: float = 0.5) -> Tuple[Dict[str, str], int]:
    """Makes HAProxy's map equal to etcd's placement; returns it and its revision.
    Refuses (Refused) when that would unplace more than max_unplace of the
    placed maps, or all of them."""
    want, rev = etcd.placement()
    groups = hap.groups()
    for name, group in sorted(want.items()):
        if not valid(name, group, groups):
            log("ignored a placement entry: bad name or a group without a backend", map=name, group=group)
    want = {k: v for k, v in want.items() if valid(k, v, groups)}
    have = hap.entries()
    gone = [k for k in have if k not in want]
    if have and gone and (len(gone) == len(have) or len(gone) > max_unplace * len(have)):
        raise Refused("etcd's placement (revision %d) would unplace %d of %d maps; kept the current one "
                      "(a deliberate removal: delete the keys one by one, or raise --max-unplace)"
                      % (rev, len(gone), len(have)))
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


def writers(etcd: Etcd) -> Dict[str, str]:
    """group -> HOST:PORT of its elected writer, from /deltamap/groups/*/writer."""
    prefix = "/deltamap/groups/"
    with etcd._post("/v3/kv/range", {"key": b64(prefix), "range_end": b64(prefix_end(prefix))}, etcd.timeout) as r:
        data = json.load(r)
    out = {}
    for kv in data.get("kvs", []):
        key = unb64(kv["key"])[len(prefix):]
        group, _, leaf = key.partition("/")
        if leaf != "writer" or not NAME.match(group):
            continue
        try:
            addr = json.loads(unb64(kv.get("value", ""))).get("address", "")
        except ValueError:
            continue
        if addr:
            out[group] = addr
    return out


def point_writers(etcd: Etcd, hap: HAProxyMap, pointed: Dict[str, str]) -> None:
    """Points writer_{group}'s server at each group's elected writer (pointed:
    what was set already, updated)."""
    backends = set(hap.command("show backend").split())
    for group, addr in writers(etcd).items():
        backend = "writer_" + group
        if backend not in backends or pointed.get(group) == addr:
            continue
        host, _, port = addr.rpartition(":")
        ip = socket.gethostbyname(host)
        servers = [ln.split()[3] for ln in hap.command("show servers state " + backend).splitlines()[2:]
                   if len(ln.split()) > 3]
        for server in servers[:1]:  # the backend's one server slot
            r = hap.command("set server %s/%s addr %s port %s" % (backend, server, ip, port))
            if "not" in r.lower() and "changed" not in r.lower():
                raise RuntimeError("HAProxy refused the writer of %s (%s): %s" % (group, addr, r.strip()))
            hap.command("enable server %s/%s" % (backend, server))
            pointed[group] = addr
            log("writer pointed", group=group, writer=addr, backend=backend)


def follow(etcd: Etcd, hap: HAProxyMap, write: bool, max_unplace: float = 0.5) -> None:
    placement, rev = sync(etcd, hap, write, max_unplace)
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
    p.add_argument("--max-unplace", type=float, default=0.5,
                   help="refuse a sync that would unplace more than this share of the placed maps (or all)")
    p.add_argument("--writer-every", type=float, default=0.25,
                   help="seconds between looks at the groups' elected writers (0 = do not point writer_ backends)")
    a = p.parse_args(argv)
    etcd, hap = Etcd(a.etcd, a.prefix), HAProxyMap(a.socket, a.map_file)
    if a.file_only:
        try:
            placement, rev = etcd.placement()
        except (OSError, urllib.error.URLError, ValueError, KeyError) as e:
            # HAProxy starts from the last placement written; it is refreshed once etcd is back.
            log("etcd unreachable: kept the last map file", error=str(e), file=a.map_file,
                exists=os.path.exists(a.map_file))
            if not os.path.exists(a.map_file):
                write_file(a.map_file, {})
            return 0
        write_file(a.map_file, {k: v for k, v in placement.items() if valid(k, v)})
        log("placement file written", maps=len(placement), revision=rev)
        return 0
    if a.once:
        sync(etcd, hap, not a.no_write_file, a.max_unplace)
        return 0
    if a.writer_every > 0:
        threading.Thread(target=writer_loop, args=(etcd, hap, a.writer_every), daemon=True).start()
    while True:
        try:
            follow(etcd, hap, not a.no_write_file, a.max_unplace)
            log("the watch ended; reading the placement again")
        except (OSError, urllib.error.URLError, RuntimeError, ValueError, KeyError) as e:
            log("placement not applied; retrying", error=str(e), retry_s=a.retry)
            time.sleep(a.retry)


def writer_loop(etcd: Etcd, hap: HAProxyMap, every: float) -> None:
    pointed: Dict[str, str] = {}
    last_error = ""
    while True:
        try:
            point_writers(etcd, hap, pointed)
            last_error = ""
        except (OSError, urllib.error.URLError, RuntimeError, ValueError, KeyError) as e:
            if str(e) != last_error:
                log("writers not pointed; retrying", error=str(e))
            last_error = str(e)
        time.sleep(every)


if __name__ == "__main__":
    sys.exit(main())
