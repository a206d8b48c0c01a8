#!/usr/bin/env python3
"""placement_watcher.py's guards and writer pointing, against stand-ins for
etcd and HAProxy's runtime API (the real ones run in ctest cluster and
group_failover):

- a sync that would unplace every map, or more than --max-unplace of them,
  is refused and HAProxy's map is left as it was; a smaller change applies;
- --file-only with etcd unreachable keeps the last map file (exit 0), and
  writes an empty one only when there is none;
- writer_{group}'s server is pointed at each group's elected writer, once.

    watcher_test.py REPO
"""

import importlib.util
import os
import sys
import tempfile
import unittest
import urllib.error

REPO = sys.argv.pop(1)
spec = importlib.util.spec_from_file_location("placement_watcher",
                                              os.path.join(REPO, "deploy", "haproxy", "placement_watcher.py"))
pw = importlib.util.module_from_spec(spec)
spec.loader.exec_module(pw)


class FakeEtcd:
    def __init__(self, placement, writers=None, down=False):
        self.want, self.writer_map, self.down = placement, writers or {}, down

    def placement(self):
        if self.down:
            raise urllib.error.URLError("connection refused")
        return dict(self.want), 7


class FakeHAProxy:
    def __init__(self, entries, map_file="/nonexistent/placement.map"):
        self.map, self.map_file, self.commands = dict(entries), map_file, []

    def groups(self):
        return {"g1", "g2"}

    def entries(self):
        return dict(self.map)

    def put(self, k, v):
        self.map[k] = v

    def delete(self, k):
        self.map.pop(k, None)

    def command(self, cmd):
        self.commands.append(cmd)
        if cmd == "show backend":
            return "# name\nwriter_g1\ngroup_g1\nany\n"
        if cmd.startswith("show servers state writer_g1"):
            return "1\n# be_id be_name srv_id srv_name srv_addr\n3 writer_g1 1 writer 10.0.0.1\n"
        return ""


class WatcherTest(unittest.TestCase):
    def test_a_sync_that_unplaces_all_or_most_maps_is_refused(self):
        have = {"a": "g1", "b": "g1", "c": "g2"}
        for want in ({}, {"a": "g1"}):
            hap = FakeHAProxy(have)
            with self.assertRaises(pw.Refused) as e:
                pw.sync(FakeEtcd(want), hap, write=False)
            self.assertIn("would unplace", str(e.exception))
            self.assertEqual(hap.map, have)  # untouched
        hap = FakeHAProxy(have)
        got, rev = pw.sync(FakeEtcd({"a": "g1", "b": "g2"}), hap, write=False)  # one of three unplaced, one moved
        self.assertEqual(hap.map, {"a": "g1", "b": "g2"})
        self.assertEqual(rev, 7)
        hap = FakeHAProxy(have)
        pw.sync(FakeEtcd({"a": "g1"}), hap, write=False, max_unplace=0.9)  # a larger share allowed on purpose
        self.assertEqual(hap.map, {"a": "g1"})
        with self.assertRaises(pw.Refused):  # but never all of them in one sync
            pw.sync(FakeEtcd({}), FakeHAProxy(have), write=False, max_unplace=1.0)
        hap = FakeHAProxy({})
        pw.sync(FakeEtcd({"a": "g1"}), hap, write=False)  # nothing placed yet: nothing to guard
        self.assertEqual(hap.map, {"a": "g1"})

    def test_file_only_keeps_the_last_file_while_etcd_is_down(self):
        d = tempfile.mkdtemp()
        path = os.path.join(d, "placement.map")
        with open(path, "w") as f:
            f.write("a g1\n")
        orig = pw.Etcd.placement
        pw.Etcd.placement = lambda self: FakeEtcd({}, down=True).placement()
        try:
            self.assertEqual(pw.main(["--file-only", "--socket", "/x", "--map-file", path]), 0)
            with open(path) as f:
                self.assertEqual(f.read(), "a g1\n")
            os.remove(path)
            self.assertEqual(pw.main(["--file-only", "--socket", "/x", "--map-file", path]), 0)
            with open(path) as f:
                self.assertEqual(f.read(), "")
        finally:
            pw.Etcd.placement = orig

    def test_writer_backends_follow_the_elected_writer(self):
        hap = FakeHAProxy({})
        orig = pw.writers
        pw.writers = lambda etcd: {"g1": "127.0.0.1:18081", "g9": "127.0.0.1:1"}
        try:
            pointed = {}
            pw.point_writers(None, hap, pointed)
            self.assertIn("set server writer_g1/writer addr 127.0.0.1 port 18081", hap.commands)
            self.assertEqual(pointed, {"g1": "127.0.0.1:18081"})  # g9 has no backend here
            hap.commands.clear()
            pw.point_writers(None, hap, pointed)
            self.assertFalse([c for c in hap.commands if c.startswith("set server")])  # once per change
        finally:
            pw.writers = orig


if __name__ == "__main__":
    unittest.main(verbosity=2)
