#!/usr/bin/python3
"""The figure of docs/EVALUATION.md "A long survey" from long_survey_bench's CSV.

    /usr/bin/python3 bench/plot_long_survey.py long_survey.csv docs/eval/long_survey.png

Four panels over the frames sent: frames per second and the server's CPU per
frame; IngestFrame latency (median, 99th percentile, largest); the server's
resident memory beside the map's cells; the share of frames localised and
the mean position error. Uses Debian's python3-matplotlib.
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(path, out):
    rows = list(csv.DictReader(open(path)))
    if not rows:
        sys.exit(f"{path}: no rows")
    col = {k: [float(r[k]) for r in rows] for k in rows[0]}
    x = col["frames"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)

    a = ax[0][0]
    a.plot(x, col["frames_per_s"], "o-", label="frames/s (client)")
    a.set_ylabel("frames per second")
    b = a.twinx()
    b.plot(x, col["server_cpu_ms_per_frame"], "s--", color="tab:red",
           label="server CPU ms/frame")
    b.set_ylabel("server CPU per frame (ms)")
    a.set_ylim(bottom=0)
    b.set_ylim(bottom=0)
    a.legend(loc="lower left")
    b.legend(loc="lower right")
    a.set_title("Throughput")

    a = ax[0][1]
    for key, label in (("latency_p50_ms", "median"),
                       ("latency_p99_ms", "99th percentile"),
                       ("latency_max_ms", "largest")):
        a.plot(x, col[key], "o-", label=label)
    a.set_yscale("log")
    a.set_ylabel("IngestFrame latency (ms)")
    a.legend()
    a.set_title("Latency per 1,000 frames")

    a = ax[1][0]
    a.plot(x, col["server_rss_mib"], "o-", label="server resident memory")
    a.set_ylabel("MiB")
    b = a.twinx()
    b.plot(x, [c / 1e3 for c in col["cells"]], "s--", color="tab:green",
           label="cells (thousands)")
    b.set_ylabel("cells (thousands)")
    a.set_ylim(bottom=0)
    b.set_ylim(bottom=0)
    a.legend(loc="upper left")
    b.legend(loc="lower right")
    a.set_xlabel("frames sent")
    a.set_title("Memory and map size")

    a = ax[1][1]
    a.plot(x, [100 * v for v in col["localized_share"]], "o-",
           label="localised (%)")
    a.set_ylabel("frames localised (%)")
    a.set_ylim(0, 105)
    b = a.twinx()
    b.plot(x, col["mean_error_m"], "s--", color="tab:purple",
           label="mean position error (m)")
    b.set_ylabel("mean position error (m)")
    b.set_ylim(bottom=0)
    a.legend(loc="lower left")
    b.legend(loc="upper right")
    a.set_xlabel("frames sent")
    a.set_title("Accuracy")

    fig.suptitle("Long survey through topomapd (long_survey_bench)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
