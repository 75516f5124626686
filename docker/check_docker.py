#!/usr/bin/python3
"""Checks docker/: the compose file parses (docker-compose config, offline)
and has what deployment needs; the Dockerfile installs with
scripts/install-deps.sh and configures cmake as scripts/test.sh does (minus
tests, benchmarks and -march=native).

    check_docker.py REPO_ROOT
Exit 0 when everything holds; otherwise prints each problem and exits 1.
"""
import os
import re
import shlex
import subprocess
import sys

import yaml

# What the image must set differently from CI.
IMAGE_OVERRIDES = {
    "TOPOMAP_NATIVE_ARCH": "OFF",
    "TOPOMAP_BUILD_TESTS": "OFF",
    "TOPOMAP_BUILD_BENCHMARKS": "OFF",
}


def joined_lines(text):
    """Shell/Dockerfile text with backslash continuations joined."""
    return re.sub(r"\\\n", " ", text).splitlines()


def cmake_defines(line):
    """{NAME: VALUE} of every -DNAME=VALUE on a cmake configure line."""
    out = {}
    for word in shlex.split(line, comments=False):
        m = re.fullmatch(r"-D([A-Za-z_0-9]+)(?::[A-Z]+)?=(.*)", word)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def configure_line(lines):
    """The cmake configure line (the one with -S), or None."""
    for line in lines:
        if re.search(r"\bcmake\s+-S\b", line):
            return line
    return None


def check_dockerfile(dockerfile, test_sh):
    problems = []
    ci = configure_line(joined_lines(test_sh))
    if ci is None:
        return ["scripts/test.sh has no cmake -S configure line"]
    want = cmake_defines(ci)
    want.update(IMAGE_OVERRIDES)
    lines = joined_lines(dockerfile)
    stages = [l for l in lines if re.match(r"\s*FROM\s", l, re.I)]
    if len(stages) < 2 or not all("debian:12" in s for s in stages):
        problems.append("want a multi-stage build, every stage FROM debian:12")
    build = [l for l in lines if re.match(r"\s*RUN\s", l)]
    if not any(re.search(r"scripts/install-deps\.sh(\s|&|$)", l) and
               "--runtime" not in l for l in build):
        problems.append("the build stage does not RUN scripts/install-deps.sh")
    if not any(re.search(r"install-deps\.sh\s+--runtime", l) for l in build):
        problems.append("the runtime stage does not RUN install-deps.sh --runtime")
    got_line = configure_line(lines)
    if got_line is None:
        problems.append("the Dockerfile has no cmake -S configure line")
    else:
        got = cmake_defines(got_line)
        for name, value in sorted(want.items()):
            if got.get(name) != value:
                problems.append("cmake -D%s: Dockerfile has %r, want %r" %
                                (name, got.get(name), value))
    users = [l.split()[1] for l in lines if re.match(r"\s*USER\s", l)]
    if not users or users[-1] in ("root", "0"):
        problems.append("the image must end with a non-root USER")
    for binary in ("topomapd", "topomap"):
        if not re.search(r"COPY\s+--from=\S+.*\b%s\b" % binary, dockerfile):
            problems.append("the runtime stage does not copy %s" % binary)
    # The package layer is cached apart from the sources: install-deps.sh
    # runs before the first COPY of the whole tree.
    copy_all = next((i for i, l in enumerate(lines)
                     if re.match(r"\s*COPY\s+\.\s", l)), None)
    deps = next((i for i, l in enumerate(lines)
                 if re.match(r"\s*RUN\s", l) and "install-deps.sh" in l), None)
    if copy_all is None or deps is None or deps > copy_all:
        problems.append("install-deps.sh must run before `COPY . ...` so "
                        "that source changes keep the package layer cached")
    return problems


def check_dockerignore(root):
    path = os.path.join(root, ".dockerignore")
    if not os.path.exists(path):
        return [".dockerignore is missing"]
    with open(path) as f:
        patterns = {l.strip() for l in f if l.strip() and not l.startswith("#")}
    return ["%s is not in .dockerignore" % p
            for p in (".git", "build", "**/*.db") if p not in patterns]


def check_compose(config):
    problems = []
    services = config.get("services", {})
    for name in ("server", "vehicle", "console"):
        if name not in services:
            problems.append("no %s service" % name)
    server = services.get("server", {})
    test = server.get("healthcheck", {}).get("test", [])
    # topomap-console: `topomap` with the TLS secrets, so that the check
    # still passes when TLS is on (issue 17 item 5).
    if "topomap-console" not in test or "health" not in test:
        problems.append(
            "the server health check must run `topomap-console health`")
    for name in ("vehicle", "console"):
        svc = services.get(name, {})
        words = " ".join(svc.get("entrypoint", []) + svc.get("command", []))
        if "topomap-console" not in words:
            problems.append("%s must call topomap-console (TLS)" % name)
        got = {x if isinstance(x, str) else x.get("source")
               for x in svc.get("secrets", [])}
        if "topomap_tls_cert" not in got:
            problems.append("%s lacks the topomap_tls_cert secret" % name)
    if "OPENCV_IO_MAX_IMAGE_PIXELS" not in server.get("environment", {}):
        problems.append("the server lacks OPENCV_IO_MAX_IMAGE_PIXELS")
    named = set(config.get("volumes", {}) or {})
    vols = server.get("volumes", [])
    if not any(isinstance(v, dict) and v.get("type") == "volume" and
               v.get("source") in named for v in vols) and not any(
                   isinstance(v, str) and v.split(":")[0] in named for v in vols):
        problems.append("the server's database is not on a named volume")
    secrets = {s if isinstance(s, str) else s.get("source")
               for s in server.get("secrets", [])}
    for s in ("topomap_tokens", "topomap_tls_cert", "topomap_tls_key"):
        if s not in secrets:
            problems.append("the server lacks the %s secret" % s)
    return problems


def check_cluster(config, template):
    """The profile `cluster` (issue 18): PostgreSQL, three replicas with
    distinct --replica-id on a postgresql:// database, and nginx from the
    shared template, which hashes on the topomap-map metadata."""
    problems = []
    services = config.get("services", {})
    names = ["postgres", "replica-1", "replica-2", "replica-3", "nginx"]
    ids = set()
    for name in names:
        svc = services.get(name)
        if svc is None:
            problems.append("no %s service (profile cluster)" % name)
            continue
        if "cluster" not in svc.get("profiles", []):
            problems.append("%s is not in the profile cluster" % name)
        if not name.startswith("replica-"):
            continue
        command = svc.get("command", [])
        if "--replica-id" not in command:
            problems.append("%s has no --replica-id" % name)
        else:
            ids.add(command[command.index("--replica-id") + 1])
        db = svc.get("environment", {}).get("TOPOMAP_DB", "")
        if not db.startswith("postgresql://"):
            problems.append("%s's TOPOMAP_DB is not a postgresql:// URI" % name)
        deps = svc.get("depends_on", {})
        if "postgres" not in deps:
            problems.append("%s does not depend on postgres" % name)
    if len(ids) != 3:
        problems.append("the three replicas need three distinct --replica-id")
    nginx = services.get("nginx", {})
    if "nginx-entrypoint" not in nginx.get("entrypoint", []):
        problems.append("nginx must start with nginx-entrypoint (the template)")
    replicas = nginx.get("environment", {}).get("TOPOMAP_REPLICAS", "").split()
    if sorted(r.split(":")[0] for r in replicas) != names[1:4]:
        problems.append("nginx's TOPOMAP_REPLICAS must name the three replicas")
    if not re.search(r"hash\s+\$http_topomap_map\s+consistent", template):
        problems.append("the nginx template does not hash on topomap-map")
    if "grpc_pass" not in template:
        problems.append("the nginx template does not grpc_pass")
    return problems


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.getcwd()
    compose = os.path.join(root, "docker", "docker-compose.yml")
    run = subprocess.run(["docker-compose", "-f", compose, "config"],
                         capture_output=True, text=True, cwd=root,
                         env=dict(os.environ, COMPOSE_INTERACTIVE_NO_CLI="1"))
    problems = []
    if run.returncode != 0:
        problems.append("docker-compose config failed:\n" + run.stderr)
    else:
        config = yaml.safe_load(run.stdout)
        problems += check_compose(config)
        with open(os.path.join(root, "docker", "nginx-cluster.conf.in")) as f:
            template = f.read()
        problems += check_cluster(config, template)
        # This check must be able to fail too: replicas sharing an id and
        # a template without the hash are caught.
        broken = yaml.safe_load(run.stdout)
        broken["services"]["replica-2"]["command"] = \
            broken["services"]["replica-1"]["command"]
        if len(check_cluster(broken, template.replace("hash", "#"))) < 2:
            problems.append("self-check: a broken cluster profile was not "
                            "caught")
    with open(os.path.join(root, "docker", "Dockerfile")) as f:
        dockerfile = f.read()
    with open(os.path.join(root, "scripts", "test.sh")) as f:
        test_sh = f.read()
    problems += check_dockerfile(dockerfile, test_sh)
    problems += check_dockerignore(root)
    # The checks must be able to fail: a Dockerfile built another way
    # (another build type, no install script) is caught.
    broken = dockerfile.replace("RelWithDebInfo", "Debug").replace(
        "RUN /src/scripts/install-deps.sh", "RUN apt-get install -y cmake")
    if len(check_dockerfile(broken, test_sh)) < 2:
        problems.append("self-check: a broken Dockerfile was not caught")
    for p in problems:
        print("FAIL:", p)
    if not problems:
        print("docker/: compose config and Dockerfile match scripts/ (ok)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
