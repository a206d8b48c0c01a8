"""A real Prometheus (Debian's package) scraping a real deltamapd, with the
alert rules of deploy/monitoring loaded, for a bounded time.

    prometheus_scrape_test.py DELTAMAPD DELTAMAP REPO

Streams a small synthetic route through a session, answers one 404, then
asks Prometheus through its HTTP API for the key series, checks that every
expression of the Grafana dashboard evaluates and names only metrics the
server exports, that the rules loaded and none fires on a healthy server,
and that killing the server turns `up` to 0 and DeltamapInstanceDown to
pending. Every process is stopped by PID; the whole run is bounded.
"""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.parse
import urllib.request

DEADLINE_S = 150


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def get(url, timeout=5):
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return r.status, r.read().decode()


def wait_for(what, fn, seconds):
    end = time.monotonic() + seconds
    last = None
    while time.monotonic() < end:
        try:
            last = fn()
            if last:
                return last
        except OSError as e:  # not listening yet
            last = e
        time.sleep(0.2)
    raise AssertionError("timed out waiting for %s (last: %r)" % (what, last))


class PrometheusScrapeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        try:
            cls.start()
        except BaseException:
            cls.tearDownClass()  # unittest does not when setUpClass fails
            raise

    @classmethod
    def start(cls):
        cls.t0 = time.monotonic()
        cls.dir = tempfile.mkdtemp(prefix="deltamap-prom-")
        cls.procs = []
        server_log = open(os.path.join(cls.dir, "server.log"), "w+")
        cls.logs = [server_log]
        cls.server = cls.spawn([DELTAMAPD, "--data-dir", os.path.join(cls.dir, "data"), "--listen", "127.0.0.1:0"],
                               server_log)

        def port():
            server_log.seek(0)
            m = re.search(r'"listen":"127\.0\.0\.1:(\d+)","msg":"serving"', server_log.read())
            return m and int(m.group(1))
        cls.port = wait_for("deltamapd", port, 30)
        cls.url = "http://127.0.0.1:%d" % cls.port
        cls.prom_port = free_port()
        cls.prom = "http://127.0.0.1:%d" % cls.prom_port
        config = os.path.join(cls.dir, "prometheus.yml")
        with open(config, "w") as f:
            f.write("global: {scrape_interval: 1s, evaluation_interval: 1s}\n"
                    "rule_files: [%s]\n"
                    "scrape_configs:\n"
                    "  - job_name: deltamapd\n"
                    "    static_configs: [{targets: ['127.0.0.1:%d']}]\n"
                    % (os.path.join(REPO, "deploy", "monitoring", "alerts.yml"), cls.port))
        cls.prometheus = cls.spawn(["prometheus", "--config.file=" + config,
                                    "--storage.tsdb.path=" + os.path.join(cls.dir, "tsdb"),
                                    "--web.listen-address=127.0.0.1:%d" % cls.prom_port],
                                   cls.log("prometheus.log"))
        wait_for("prometheus ready", lambda: get(cls.prom + "/-/ready")[0] == 200, 60)
        cls.drive()

    @classmethod
    def log(cls, name):
        f = open(os.path.join(cls.dir, name), "w")
        cls.logs.append(f)
        return f

    @classmethod
    def spawn(cls, argv, log):
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        cls.procs.append(p)
        return p

    @classmethod
    def scrapes(cls):
        return cls.value('count_over_time(up{job="deltamapd"}[10m])') or 0

    @classmethod
    def drive(cls):
        # Scraped before anything happens: the first 404 and the first
        # frames must show in increase() and rate() against those zeros.
        wait_for("two scrapes", lambda: cls.scrapes() >= 2, 30)
        def run(*args):
            subprocess.run([DELTAMAP] + list(args) + ["--server", cls.url], check=True, timeout=60,
                           stdout=subprocess.DEVNULL)
        subprocess.run([DELTAMAP, "synth", "--out-dir", cls.dir, "--frames", "400", "--dim", "32"], check=True,
                       timeout=60, stdout=subprocess.DEVNULL)
        run("upload", "m", "ref", os.path.join(cls.dir, "ref.npy"), "--create", "-L", "8", "--pca", "0")
        run("stream", "m", os.path.join(cls.dir, "query.npy"), "--batch", "10", "--quiet")
        with open(os.path.join(cls.dir, "query.npy"), "rb") as f:
            cls.frames = int(re.search(rb"'shape': \((\d+),", f.read(256)).group(1))
        try:
            get(cls.url + "/v1/maps/nope")
        except urllib.error.HTTPError as e:
            assert e.code == 404
        # Prometheus has scraped the finished stream.
        wait_for("the streamed frames in Prometheus",
                 lambda: cls.value('sum(deltamap_frames_total{kind="session"})') == cls.frames, 30)
        after = cls.scrapes()
        wait_for("two more scrapes", lambda: cls.scrapes() >= after + 2, 30)

    @classmethod
    def tearDownClass(cls):
        for p in cls.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in cls.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for log in getattr(cls, "logs", []):
            log.close()
        shutil.rmtree(cls.dir, ignore_errors=True)

    @classmethod
    def query(cls, expr):
        status, body = get(cls.prom + "/api/v1/query?" + urllib.parse.urlencode({"query": expr}))
        ans = json.loads(body)
        assert ans["status"] == "success", (expr, ans)
        return ans["data"]["result"]

    @classmethod
    def value(cls, expr):
        r = cls.query(expr)
        return float(r[0]["value"][1]) if r else None

    def test_01_key_series(self):
        self.assertEqual(self.value('up{job="deltamapd"}'), 1.0)
        self.assertEqual(self.value('sum(deltamap_frames_total{kind="session"})'), float(self.frames))
        self.assertGreater(self.value('sum(deltamap_frames_total{kind="session",outcome="matched"})'), 0.75 * self.frames)
        # The 404 series existed at 0 before the first 404, so increase() sees it.
        self.assertGreater(self.value('increase(deltamap_http_requests_total{code="404",method="GET",'
                                      'route="/v1/maps/{map}"}[1m])'), 0.0)
        self.assertEqual(self.value('sum(deltamap_http_requests_total{code=~"5.."})'), 0.0)
        self.assertEqual(self.value('deltamap_maps{state="ready"}'), 1.0)
        self.assertEqual(self.value('deltamap_map_build_progress{map="m"}'), 1.0)
        self.assertEqual(self.value('deltamap_build_duration_seconds_count'), 1.0)
        info = self.query("deltamap_build_info")
        self.assertEqual(len(info), 1)
        self.assertTrue(info[0]["metric"]["version"])
        p99 = self.value('histogram_quantile(0.99, sum by (le) (rate(deltamap_session_batch_duration_seconds_bucket[1m])))')
        self.assertTrue(p99 is not None and 0 < p99 < 1, p99)
        self.assertGreater(self.value("process_resident_memory_bytes"), 1e6)
        self.assertGreater(self.value("process_open_fds"), 3)
        self.assertGreater(self.value('deltamap_data_dir_bytes{kind="free"}'), 0)

    def test_02_dashboard_expressions_evaluate_on_exported_metrics(self):
        with open(os.path.join(REPO, "deploy", "monitoring", "grafana-dashboard.json")) as f:
            dash = json.load(f)
        exported = set(re.findall(r"^([a-z_:]+?)(?:_bucket|_sum|_count)?(?:\{| )", get(self.url + "/metrics")[1], re.M))
        exprs = [t["expr"] for p in dash["panels"] for t in p["targets"]]
        self.assertGreaterEqual(len(exprs), 15)
        for e in exprs:
            names = set(re.findall(r"\b((?:deltamap|process)_[a-z_]+)", e))
            for n in names:
                base = re.sub(r"_(bucket|sum|count)$", "", n)
                self.assertIn(base, exported, "%s: %s is not exported" % (e, n))
            concrete = e.replace("$__rate_interval", "1m").replace('instance=~"$instance"', 'instance=~".*"')
            self.query(concrete)  # evaluates (status success)
        some = [e for e in exprs if "frames_total" in e or "sessions_active" in e]
        for e in some:
            self.assertTrue(self.query(e.replace("$__rate_interval", "1m").replace("$instance", ".*")), e)

    def test_03_rules_loaded_and_quiet_on_a_healthy_server(self):
        groups = json.loads(get(self.prom + "/api/v1/rules")[1])["data"]["groups"]
        rules = [r for g in groups for r in g["rules"]]
        self.assertEqual(len(rules), 12)  # deploy/monitoring/alerts.yml
        self.assertTrue(all(r["health"] == "ok" for r in rules), rules)
        alerts = json.loads(get(self.prom + "/api/v1/alerts")[1])["data"]["alerts"]
        self.assertEqual(alerts, [])

    def test_04_a_killed_server_is_down_and_its_alert_pending(self):
        os.killpg(self.server.pid, signal.SIGKILL)
        self.server.wait()
        wait_for("up == 0", lambda: self.value('up{job="deltamapd"}') == 0.0, 20)

        def pending():
            alerts = json.loads(get(self.prom + "/api/v1/alerts")[1])["data"]["alerts"]
            return [a for a in alerts if a["labels"]["alertname"] == "DeltamapInstanceDown" and a["state"] == "pending"]
        wait_for("DeltamapInstanceDown pending", pending, 20)
        self.assertLess(time.monotonic() - self.t0, DEADLINE_S)


if __name__ == "__main__":
    DELTAMAPD, DELTAMAP, REPO = (os.path.abspath(a) for a in sys.argv[1:4])
    del sys.argv[1:4]
    signal.alarm(DEADLINE_S + 30)  # bounded even if a wait above hangs
    unittest.main(verbosity=2)
