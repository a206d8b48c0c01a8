#!/usr/bin/env python3
"""Keeps the product code in rooms a reader can enter: no function over
MAX_FUNCTION lines in index/, storage/, api/, server/ and clients/, and no
source or header file over MAX_FILE lines in index/, storage/, api/ and
server/ (clients/ is not held to the file limit yet).

Function extents come from Universal Ctags (its `end:` field), so lambdas
count towards the function that holds them. Usage: check_sizes.py REPO_ROOT
"""
import pathlib
import shutil
import subprocess
import sys

MAX_FUNCTION = 100
MAX_FILE = 600
PRODUCT = ["index", "storage", "api", "server", "clients"]
FILE_LIMITED = ["index", "storage", "api", "server"]


def functions(root):
    files = [str(p) for d in PRODUCT for p in sorted((root / d).rglob("*"))
             if p.suffix in (".cc", ".h", ".inc")]
    ctags = shutil.which("ctags-universal") or shutil.which("ctags")
    out = subprocess.run([ctags, "--c++-kinds=f", "--fields=+ne", "--language-force=C++", "-o", "-"] + files,
                         check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        parts = line.split("\t")
        fields = dict(f.split(":", 1) for f in parts[3:] if ":" in f)
        if "line" in fields and "end" in fields:
            yield parts[0], parts[1], int(fields["line"]), int(fields["end"])


def main():
    root = pathlib.Path(sys.argv[1]).resolve()
    bad = []
    seen = 0
    for name, path, start, end in functions(root):
        seen += 1
        n = end - start + 1
        if n > MAX_FUNCTION:
            bad.append(f"{pathlib.Path(path).relative_to(root)}:{start}: {name} has {n} lines (limit {MAX_FUNCTION})")
    for d in FILE_LIMITED:
        for p in sorted((root / d).rglob("*")):
            if p.suffix not in (".cc", ".h", ".inc"):
                continue
            n = sum(1 for _ in p.open(encoding="utf-8"))
            if n > MAX_FILE:
                bad.append(f"{p.relative_to(root)}: {n} lines (limit {MAX_FILE})")
    if seen < 100:
        bad.append(f"only {seen} functions found: is ctags Universal Ctags?")
    for b in bad:
        print(b)
    print(f"{seen} functions checked, {len(bad)} over the limits")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
