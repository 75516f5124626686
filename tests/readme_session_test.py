#!/usr/bin/python3
"""The README's console session, replayed: the `text` block of README.md's
"The console" section is run command by command against a real topomapd
(a free loopback port, a temporary database) on the frames that
scripts/make_readme_frames.py writes, and every line the console prints to
stdout must be the README's line: the same words and punctuation, and the
same numbers up to 2% (or 0.002 for values printed to three decimals, so
-0.000 is 0.000): SIFT's and the GCS's floating point may round otherwise
on another CPU, and a node more or less must not fail CI there. A path's
planning time and a backup's size in bytes are not compared. The progress
line (`frame 19/20 ...`, stderr, rewritten in place) is not compared.

    readme_session_test.py TOPOMAPD TOPOMAP REPO_ROOT
"""
import os
import re
import socket
import subprocess
import sys
import tempfile
import time

MASKS = [(re.compile(r"\d+(\.\d+)? ms\)"), "<ms>)"),
         (re.compile(r"\(\d+ bytes\)"), "(<bytes>)")]
PROGRESS = re.compile(r"^frame \d+/\d+ ")


def session(readme):
    """[(command, [expected stdout lines])] of the console section's block."""
    text = open(readme).read()
    section = text[text.index("## The console"):]
    block = section[section.index("```text\n") + len("```text\n"):]
    block = block[:block.index("```\n")]
    steps = []
    for line in block.splitlines():
        if line.startswith("$ "):
            steps.append((line[2:], []))
        elif steps and not PROGRESS.match(line):
            steps[-1][1].append(line)
    return steps


NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def masked(line):
    for pattern, replacement in MASKS:
        line = pattern.sub(replacement, line)
    return line


def same_line(got, want):
    """Equal words, numbers within the tolerance of the module's doc."""
    got, want = masked(got), masked(want)
    if NUMBER.sub("#", got) != NUMBER.sub("#", want):
        return False
    for a, b in zip(NUMBER.findall(got), NUMBER.findall(want)):
        x, y = float(a), float(b)
        tolerance = max(0.02 * abs(y), 0.002 if "." in b else 0.0)
        if abs(x - y) > tolerance:
            return False
    return True


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    topomapd, topomap, root = (os.path.abspath(a) for a in sys.argv[1:4])
    steps = session(os.path.join(root, "README.md"))
    if len(steps) < 5:
        sys.exit(f"README's console session has only {len(steps)} commands")
    with tempfile.TemporaryDirectory() as work:
        subprocess.run(["/usr/bin/python3",
                        os.path.join(root, "scripts/make_readme_frames.py"),
                        os.path.join(work, "frames")], check=True)
        port = free_port()
        log = open(os.path.join(work, "server.log"), "w")
        server = subprocess.Popen(
            [topomapd, "--listen", f"127.0.0.1:{port}", "--db",
             os.path.join(work, "session.db"), "--drain-seconds", "1"],
            stdout=log, stderr=subprocess.STDOUT)
        env = dict(os.environ, TOPOMAP_SERVER=f"127.0.0.1:{port}")
        try:
            for _ in range(100):
                if subprocess.run([topomap, "health"], env=env,
                                  capture_output=True).returncode == 0:
                    break
                time.sleep(0.1)
            failures = []
            for command, expected in steps:
                args = command.split()
                if args[0] != "topomap":
                    sys.exit(f"not a console command: {command}")
                run = subprocess.run([topomap] + args[1:], cwd=work, env=env,
                                     capture_output=True, text=True)
                got = run.stdout.splitlines()
                if run.returncode != 0:
                    failures.append(f"$ {command}\n  exit {run.returncode}: "
                                    f"{run.stderr.strip()}")
                    continue
                if len(got) != len(expected) or not all(
                        same_line(a, b) for a, b in zip(got, expected)):
                    failures.append(
                        f"$ {command}\n  README:\n    " +
                        "\n    ".join(expected) + "\n  printed:\n    " +
                        "\n    ".join(got))
            if failures:
                sys.exit("the README's console session is not what the "
                         "console prints:\n" + "\n".join(failures))
            print(f"{len(steps)} commands of the README's session replayed "
                  "exactly")
        finally:
            server.terminate()
            code = server.wait(timeout=30)
            if code != 0:
                sys.exit(f"topomapd exited {code}: "
                         + open(os.path.join(work, "server.log")).read())


if __name__ == "__main__":
    main()
