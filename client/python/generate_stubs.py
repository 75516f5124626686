#!/usr/bin/python3
"""Writes the importable topomap Python package to OUT_DIR: the hand-written
sources of this folder (topomap/, grpc_health/) and the stubs protoc
generates from the repository's proto/ with Debian's grpc_python_plugin.

    /usr/bin/python3 client/python/generate_stubs.py OUT_DIR [--proto-dir DIR]

Afterwards `PYTHONPATH=OUT_DIR /usr/bin/python3 -c "import topomap"` works
(or a .pth file naming OUT_DIR in site-packages; docs/PYTHON.md). CMake runs
this into build/python (target topomap_python), and setup.py runs
generate() into its build folder for `pip install`.

The health service's proto is generated as grpc_health/v1/health.proto,
the module path of PyPI's grpcio-health-checking: generated from
grpc/health/v1/ its modules would be grpc.health.v1 and shadow grpcio's
own `grpc` package.
"""
import argparse
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_PROTO_DIR = os.path.normpath(os.path.join(HERE, "..", "..", "proto"))
PACKAGES = ("topomap", "grpc_health")


def _tool(name):
    path = shutil.which(name)
    if path is None:
        raise RuntimeError(
            "%s not found: install Debian's protobuf-compiler and "
            "protobuf-compiler-grpc (scripts/install-deps.sh)" % name)
    return path


def generate(out_dir, proto_dir=DEFAULT_PROTO_DIR, copy_sources=True):
    """Generates the stubs into out_dir (and copies the sources first)."""
    os.makedirs(out_dir, exist_ok=True)
    if copy_sources:
        for pkg in PACKAGES:
            shutil.copytree(os.path.join(HERE, pkg), os.path.join(out_dir, pkg),
                            dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__",
                                                          "*_pb2*.py"))
    protoc = _tool("protoc")
    plugin = _tool("grpc_python_plugin")
    with tempfile.TemporaryDirectory(prefix="topomap-proto-") as staged:
        # topomap.proto as it is; health.proto under the grpc_health path.
        os.makedirs(os.path.join(staged, "topomap", "v1"))
        os.makedirs(os.path.join(staged, "grpc_health", "v1"))
        shutil.copy(os.path.join(proto_dir, "topomap", "v1", "topomap.proto"),
                    os.path.join(staged, "topomap", "v1", "topomap.proto"))
        shutil.copy(os.path.join(proto_dir, "grpc", "health", "v1",
                                 "health.proto"),
                    os.path.join(staged, "grpc_health", "v1", "health.proto"))
        subprocess.run(
            [protoc, "--proto_path=" + staged, "--python_out=" + out_dir,
             "--pyi_out=" + out_dir, "--grpc_out=" + out_dir,
             "--plugin=protoc-gen-grpc=" + plugin,
             "topomap/v1/topomap.proto", "grpc_health/v1/health.proto"],
            check=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out_dir")
    parser.add_argument("--proto-dir", default=DEFAULT_PROTO_DIR)
    args = parser.parse_args()
    generate(args.out_dir, args.proto_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
