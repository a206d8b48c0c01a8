"""The web console (/ui) in a real headless Chromium (Debian's package)
against a real deltamapd with keys, on loopback, bounded in time.

    console_test.py DELTAMAPD DELTAMAP OUT_DIR

Makes a map with positions, opens a session and posts 200 frames through
it, then loads /ui/#key=...&map=m&session=ID in Chromium and checks the DOM
after the page's own requests: the map listed as ready, the route drawn with
the session's current place on it, one trace point per matched answer of the
session's trace (asked of the API directly), the key kept for the tab and
not left in the page, the server's rates shown. Also: /ui redirects to
/ui/, the files carry a same-origin Content-Security-Policy, an unknown
file is a JSON 404. Writes OUT_DIR/console.png (a screenshot).
"""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.error
import urllib.request

ADMIN, VEHICLE = "admin-secret-123", "vehicle-secret-456"


def request(url, key=None, body=None, method=None, headers=None):
    h = dict(headers or {})
    if key:
        h["Authorization"] = "Bearer " + key
    req = urllib.request.Request(url, data=body, method=method, headers=h)

    class NoRedirect(urllib.request.HTTPRedirectHandler):
        def redirect_request(self, *a, **k):
            return None
    try:
        with urllib.request.build_opener(NoRedirect).open(req, timeout=30) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


class ConsoleTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="deltamap-ui-")
        cls.log = open(os.path.join(cls.dir, "server.log"), "w+")
        cls.server = subprocess.Popen([DELTAMAPD, "--data-dir", os.path.join(cls.dir, "data"), "--listen",
                                       "127.0.0.1:0", "--admin-key", ADMIN, "--vehicle-key", VEHICLE],
                                      stdout=cls.log, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            cls.start()
        except BaseException:
            cls.tearDownClass()
            raise

    @classmethod
    def start(cls):
        port = None
        for _ in range(300):
            cls.log.seek(0)
            m = re.search(r'"listen":"127\.0\.0\.1:(\d+)","msg":"serving"', cls.log.read())
            if m:
                port = int(m.group(1))
                break
            time.sleep(0.05)
        assert port, "deltamapd did not start"
        cls.url = "http://127.0.0.1:%d" % port
        run = lambda *a: subprocess.run([DELTAMAP] + list(a), check=True, timeout=120, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
        d = cls.dir
        run("synth", "--out-dir", d, "--frames", "1200", "--dim", "64")
        run("upload", "m", "ref", d + "/ref.npy", "--create", "-L", "8", "--pca", "0", "--positions",
            d + "/ref_positions.npy", "--server", cls.url, "--key", ADMIN)
        status, _, body = request(cls.url + "/v1/maps/m/sessions", VEHICLE, b"{}", "POST",
                                  {"Content-Type": "application/json"})
        assert status == 201, body
        cls.session = json.loads(body)["session_id"]
        for seq in range(0, 200, 20):
            run("slice", d + "/query.npy", str(seq), "20", d + "/batch.npy")
            with open(d + "/batch.npy", "rb") as f:
                status, _, body = request("%s/v1/sessions/%s/frames?seq=%d" % (cls.url, cls.session, seq), VEHICLE,
                                          f.read(), "POST", {"Content-Type": "application/x-npy"})
            assert status == 200, body

    @classmethod
    def tearDownClass(cls):
        if cls.server.poll() is None:
            os.killpg(cls.server.pid, signal.SIGTERM)
            try:
                cls.server.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(cls.server.pid, signal.SIGKILL)
                cls.server.wait()
        cls.log.close()
        shutil.rmtree(cls.dir, ignore_errors=True)

    def chromium(self, *args):
        argv = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                "--virtual-time-budget=8000", "--window-size=1280,900"] + list(args)
        r = subprocess.run(argv, capture_output=True, timeout=90)
        self.assertEqual(r.returncode, 0, r.stderr.decode(errors="replace")[-2000:])
        return r.stdout.decode()

    def page(self):
        return "%s/ui/#key=%s&map=m&session=%s" % (self.url, ADMIN, self.session)

    def test_files_redirect_and_headers(self):
        status, headers, _ = request(self.url + "/ui")
        self.assertEqual((status, headers.get("Location")), (308, "/ui/"))
        for path, kind in (("/ui/", "text/html"), ("/ui/app.js", "text/javascript"), ("/ui/style.css", "text/css")):
            status, headers, body = request(self.url + path)
            self.assertEqual(status, 200, path)
            self.assertTrue(headers["Content-Type"].startswith(kind), headers)
            self.assertIn("default-src 'self'", headers["Content-Security-Policy"])
            self.assertEqual(headers["X-Content-Type-Options"], "nosniff")
            self.assertGreater(len(body), 500)
        status, _, body = request(self.url + "/ui/nope.js")
        self.assertEqual(status, 404)
        self.assertEqual(json.loads(body)["error"]["code"], "NotFound")
        # The data the page reads needs the keys, as for any client.
        self.assertEqual(request(self.url + "/v1/sessions")[0], 401)
        self.assertEqual(request(self.url + "/v1/sessions", VEHICLE)[0], 403)

    def test_the_page_lists_the_map_and_draws_the_session(self):
        dom = self.chromium("--dump-dom", self.page())
        self.assertRegex(dom, r'<tr data-map="m"[^>]*><td>m</td><td class="state-ready">ready</td>')
        self.assertIn("1200 frames at their uploaded positions", dom)
        self.assertIn('class="route"', dom)
        self.assertRegex(dom, r'class="here" data-frame="\d+"')
        # One point per matched answer in the session's trace.
        _, _, body = request("%s/v1/sessions/%s/trace" % (self.url, self.session), VEHICLE)
        trace = json.loads(body)["trace"]
        matched = [t for t in trace if t["frame"] >= 0 and t["centre"] >= 0]
        self.assertGreater(len(matched), 150)
        points = re.findall(r'<circle [^>]*class="pt"[^>]*>', dom)
        self.assertEqual(len(points), len(matched))
        last = [p for p in points if 'data-seq="%d"' % trace[-1]["seq"] in p]
        self.assertTrue(last, "the newest answer is not drawn")
        # The route driven forward: matched frames rise with the query frame.
        first = [t["frame"] for t in matched if not t["revised"]]
        rising = sum(1 for a, b in zip(first, first[1:]) if b >= a)
        self.assertGreater(rising / (len(first) - 1), 0.9)
        self.assertIn("%d answers, next seq 200" % len(trace), dom)
        # The key: kept for the tab, not in the page; the rates from /metrics.
        self.assertIn("key set for this tab", dom)
        self.assertNotIn(ADMIN, dom)
        self.assertRegex(dom, r'id="frame-rate">[0-9.]+ frames/s<')
        self.assertRegex(dom, r'id="sessions-open">1 sessions<')
        self.assertIn("1 open session(s)", dom)  # the admin key lists sessions

    def test_without_a_key_the_page_says_so(self):
        dom = self.chromium("--dump-dom", self.url + "/ui/")
        self.assertIn("this needs a key", dom)
        self.assertIn(">no key<", dom)

    def test_zz_screenshot(self):
        out = os.path.join(OUT, "console.png")
        self.chromium("--screenshot=" + out, self.page())
        with open(out, "rb") as f:
            self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")
        self.assertGreater(os.path.getsize(out), 20000)


if __name__ == "__main__":
    DELTAMAPD, DELTAMAP, OUT = (os.path.abspath(a) for a in sys.argv[1:4])
    del sys.argv[1:4]
    os.makedirs(OUT, exist_ok=True)
    signal.alarm(400)  # bounded even if Chromium hangs
    unittest.main(verbosity=2)
