#!/usr/bin/python3
"""What the service adds to the engine, measured so that machine noise cancels.

Runs server_bench's three ingest benchmarks (engine one frame at a time,
engine reading ahead, topomapd over gRPC) back to back for several rounds,
and reports per round and as medians the gRPC / engine ratios of frames per
second, and the CPU milliseconds per frame of each. On a shared machine the
speed of the same work drifts by 10-15% over minutes; a ratio taken within
one round, a few seconds apart, is far steadier than two medians taken
minutes apart.

Usage: bench/ingest_ratio.py BUILD_DIR [--rounds N] [--vehicles 1 4]
"""

import argparse
import json
import statistics
import subprocess
import sys

BENCHMARKS = ("BM_EngineIngest", "BM_EngineIngestReadAhead", "BM_GrpcIngest")


def run(bench, name, vehicles):
    """Counters of one benchmark run, e.g. {'frames_per_s': 48.1, ...}."""
    out = subprocess.run(
        [bench, f"--benchmark_filter=^{name}/{vehicles}/",
         "--benchmark_format=json"],
        check=True, capture_output=True, text=True).stdout
    runs = json.loads(out)["benchmarks"]
    if len(runs) != 1 or runs[0].get("error_occurred"):
        sys.exit(f"{name}/{vehicles}: no result")
    return runs[0]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("build_dir")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--vehicles", type=int, nargs="+", default=[1, 4])
    args = parser.parse_args()
    bench = f"{args.build_dir}/bench/server_bench"

    for vehicles in args.vehicles:
        print(f"{vehicles} vehicle(s): frames/s (CPU ms per frame)")
        print("round  engine        engine-ahead  grpc          "
              "grpc/engine  grpc/ahead")
        serial_ratios, ahead_ratios = [], []
        cpu = {name: [] for name in BENCHMARKS}
        for r in range(1, args.rounds + 1):
            got = {name: run(bench, name, vehicles) for name in BENCHMARKS}
            fps = {n: got[n]["frames_per_s"] for n in BENCHMARKS}
            for n in BENCHMARKS:
                cpu[n].append(got[n]["cpu_ms_per_frame"])
            serial_ratios.append(fps["BM_GrpcIngest"] / fps["BM_EngineIngest"])
            ahead_ratios.append(
                fps["BM_GrpcIngest"] / fps["BM_EngineIngestReadAhead"])
            cells = "  ".join(
                f"{fps[n]:5.1f} ({got[n]['cpu_ms_per_frame']:4.1f})"
                for n in BENCHMARKS)
            print(f"{r:5d}  {cells}  {serial_ratios[-1]:11.2f}  "
                  f"{ahead_ratios[-1]:10.2f}", flush=True)
        print(f"median ratio: grpc/engine {statistics.median(serial_ratios):.2f}"
              f" (min {min(serial_ratios):.2f}), grpc/ahead "
              f"{statistics.median(ahead_ratios):.2f}"
              f" (min {min(ahead_ratios):.2f})")
        print("median CPU ms per frame: " + ", ".join(
            f"{n} {statistics.median(cpu[n]):.1f}" for n in BENCHMARKS))
        print()


if __name__ == "__main__":
    main()
