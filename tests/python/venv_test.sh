#!/usr/bin/env bash
# The Python client as a user installs it: pip into a new venv (no network:
# --no-build-isolation --no-index, Debian's setuptools and wheel via
# --system-site-packages, which also gives Debian's numpy), then its tests
# run from a directory outside the repository against a real deltamapd.
#   venv_test.sh DELTAMAPD REPO WORKDIR
set -euo pipefail
deltamapd=$(realpath "$1") repo=$(realpath "$2") work=$3
rm -rf "$work" && mkdir -p "$work"
/usr/bin/python3 -m venv --system-site-packages "$work/venv"
# A copy: setuptools writes build/ and *.egg-info beside the sources it builds.
cp -r "$repo/clients/python" "$work/src"
"$work/venv/bin/pip" install --quiet --no-build-isolation --no-index "$work/src"
cp "$repo/tests/python/test_client.py" "$work/"
cd "$work"
"$work/venv/bin/python" -c 'import deltamap_client, numpy; print("deltamap_client", deltamap_client.__version__,
      "from", deltamap_client.__file__, "numpy", numpy.__version__)'
DELTAMAP_BIN="$deltamapd" DELTAMAP_EXPECT_INSTALLED=1 "$work/venv/bin/python" -W error::DeprecationWarning \
  -m unittest -v test_client
