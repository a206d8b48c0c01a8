"""One HTTP request with the standard library, for the Python tests and
benchmarks that drive real servers on loopback (tests/cluster,
tests/bench): (status, body) for every answer, errors included; status 0
when nothing answered."""

import urllib.error
import urllib.request


def http(method, url, body=None, headers=None, timeout=30):
    req = urllib.request.Request(url, data=body, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()
    except OSError:
        return 0, b""
