#!/usr/bin/python3
"""Checks that the runtime packages of scripts/install-deps.sh carry every
shared library the binaries load.

The Docker image's runtime stage installs only `install-deps.sh --runtime`;
a library the build links but that list does not pull in (directly or as a
dependency) makes topomapd fail to start in the container only. For each
library `ldd` resolves for the given binaries, `dpkg -S` names its package,
which must be a runtime package or in their dependency closure
(`apt-cache depends --recurse`). Exit 0 when every one is, 1 with the
missing ones listed, 77 (skipped) without apt's package lists.

usage: check_runtime_packages.py ROOT BINARY [BINARY ...]
"""
import os
import re
import subprocess
import sys


def runtime_packages(root):
    text = open(f"{root}/scripts/install-deps.sh").read()
    block = re.search(r"runtime_packages=\((.*?)\)", text, re.S)
    if not block:
        sys.exit("no runtime_packages=( ... ) in scripts/install-deps.sh")
    return block.group(1).split()


def closure(packages):
    r = subprocess.run(
        ["apt-cache", "depends", "--recurse", "--no-recommends",
         "--no-suggests", "--no-conflicts", "--no-breaks", "--no-replaces",
         "--no-enhances"] + packages,
        capture_output=True, text=True)
    names = set()
    for line in r.stdout.splitlines():
        if not line.startswith(" "):
            names.add(line.strip().split(":")[0])
    if r.returncode != 0 or not set(packages) <= names:
        # No package lists (a machine that never ran apt-get update): the
        # dependencies cannot be known here. 77 = skipped, for CTest.
        print("skipped: apt-cache does not know the runtime packages "
              f"(run apt-get update): {r.stderr.strip()[:200]}")
        sys.exit(77)
    return names


def libraries(binary):
    out = subprocess.run(["ldd", binary], capture_output=True, text=True,
                         check=True).stdout
    found = {}
    for line in out.splitlines():
        m = re.match(r"\s*(\S+) => (/\S+)", line)
        if m:
            found[m.group(1)] = m.group(2)
    return found


def packages_of(paths):
    """{path: package} for the paths dpkg knows, in one dpkg -S call per
    spelling (dpkg -S reads every package's file list, about a second)."""
    def ask(candidates):
        r = subprocess.run(["dpkg", "-S"] + sorted(candidates),
                           capture_output=True, text=True)
        owners = {}
        for line in r.stdout.splitlines():
            package, _, path = line.partition(": ")
            owners[path.strip()] = package.split(":")[0].strip()
        return owners

    # BLAS and LAPACK are reached through /etc/alternatives.
    real = {p: os.path.realpath(p) for p in paths}
    owners = ask(set(real.values()))
    # /lib is a symlink to /usr/lib on Debian 12; dpkg knows one spelling.
    other = {r: (r[4:] if r.startswith("/usr/") else "/usr" + r)
             for r in real.values() if r not in owners}
    if other:
        again = ask(set(other.values()))
        for r, o in other.items():
            if o in again:
                owners[r] = again[o]
    return {p: owners.get(r) for p, r in real.items()}


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    root, binaries = sys.argv[1], sys.argv[2:]
    wanted = runtime_packages(root)
    have = closure(wanted)
    missing = []
    needed = {binary: libraries(binary) for binary in binaries}
    owners = packages_of({p for libs in needed.values() for p in libs.values()})
    for binary, libs in needed.items():
        for name, path in sorted(libs.items()):
            package = owners[path]
            if package is None:
                missing.append(f"{binary}: {name} ({path}) belongs to no package")
            elif package not in have:
                missing.append(f"{binary}: {name} is in {package}, which the "
                               "runtime packages do not pull in")
    if missing:
        print("\n".join(missing))
        return 1
    print(f"{len(binaries)} binaries: every library is in the closure of "
          f"{len(wanted)} runtime packages ({len(have)} packages)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
