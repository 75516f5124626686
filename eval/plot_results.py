#!/usr/bin/python3
"""Figures and tables of docs/EVALUATION.md from topomap_eval's JSON.

    /usr/bin/python3 eval/plot_results.py RESULTS_DIR OUT_DIR

writes OUT_DIR/{growth,loop,robustness,fusion,cost,quality,nodes,survey,
generalise}.png for the
experiments present in RESULTS_DIR and prints the report's tables as
Markdown. Uses Debian's python3-matplotlib (no network, no pip).
"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# The papers' numbers, as printed in their tables.
PAPER_GROWTH = [(50, 5108, 76), (120, 9360, 198), (171, 11628, 287),
                (342, 23256, 386), (684, 46512, 545), (1026, 69768, 683)]
PAPER_TABLE2 = [(0.33, 0.09), (0.68, 0.35), (1.00, 0.17)]
PAPER_FUSION = {"laser": (7399, 195, 0.97365, 500, 340, 0.32),
                "camera": (3028, 201, 0.93362, 650, 550, 0.1538)}


def load(d, name):
    p = os.path.join(d, name + ".json")
    return json.load(open(p)) if os.path.exists(p) else None


def save(fig, out, name):
    """Lays out `fig` and writes it to OUT_DIR/name.png."""
    fig.tight_layout()
    fig.savefig(os.path.join(out, name + ".png"), dpi=110)


def plot_trajectories(ax, truth, odometry, corrected):
    """Truth, odometry and corrected x/y tracks, seen from above the seabed."""
    ax.plot([p[0] for p in truth], [p[1] for p in truth], "k-", lw=2,
            label="truth")
    ax.plot([p[0] for p in odometry], [p[1] for p in odometry], "r-", lw=0.8,
            label="visual odometry")
    ax.plot([p[0] for p in corrected], [p[1] for p in corrected], "b-",
            lw=0.8, label="topomap (corrected)")
    ax.set_aspect("equal")
    ax.invert_yaxis()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def finish_error_axis(ax, xs, xlabel, title):
    """Ticks, labels and legend of a mean-position-error plot over `xs`."""
    ax.set_xticks(list(xs))
    ax.set_xlabel(xlabel)
    ax.set_ylabel("mean position error (m)")
    ax.set_title(title)
    ax.legend(fontsize=7)


def growth(r, out):
    fig, ax = plt.subplots(figsize=(6.4, 4))
    n = r["nodes_per_frame"]
    ax.plot(range(1, len(n) + 1), n, label="topomap nodes (camera map)")
    per = len(n) // 3
    for p in (1, 2):
        ax.axvline(p * per, color="grey", lw=0.8, ls=":")
    ax2 = ax.twinx()
    ax2.plot([f for f, _, _ in PAPER_GROWTH], [m for _, _, m in PAPER_GROWTH],
             "o--", color="C3", label="paper, Table I (right axis)")
    ax.set_xlabel("frames")
    ax.set_ylabel("nodes (topomap)")
    ax2.set_ylabel("nodes (paper)")
    ax.set_title("Map growth on the loop flown three times")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="lower right")
    save(fig, out, "growth")
    print("\n### Map growth (first paper, Table I)\n")
    print("| paper frames | paper key points | paper nodes | our frames "
          "| our key points | our nodes | nodes / key points |")
    print("|---|---|---|---|---|---|---|")
    for g, (pf, pk, pn) in zip(r["growth"], PAPER_GROWTH):
        print(f"| {pf} | {pk} | {pn} | {g['frames']} | {g['keypoints']} | "
              f"{g['nodes']} | {g['nodes'] / g['keypoints']:.1%} |")


def loop(r, out):
    import math
    t, o, c = r["truth_xy"], r["odometry_xy"], r["corrected_xy"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    plot_trajectories(a, t, o, c)
    a.legend(loc="upper right", fontsize=8)
    a.set_title("Three passes over the reference")
    eo = [math.dist(p, q) for p, q in zip(o, t)]
    ec = [math.dist(p, q) for p, q in zip(c, t)]
    b.plot(eo, "r-", lw=0.8, label="visual odometry")
    b.plot(ec, "b-", lw=0.8, label="topomap (corrected)")
    per = len(t) // 3
    for p in (1, 2):
        b.axvline(p * per, color="grey", lw=0.8, ls=":")
    b.set_xlabel("frame")
    b.set_ylabel("position error (m)")
    b.legend(fontsize=8)
    b.set_title("Error per frame (cf. first paper, Figure 9)")
    save(fig, out, "loop")
    print("\n### Localisation against odometry (first paper, Table II)\n")
    print("| pass | paper VO | paper SOM | paper SOM/VO | our VO | our corrected "
          "| our corrected/VO | our VO (m) | our corrected (m) | localised |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for p, (pv, ps) in zip(r["passes"], PAPER_TABLE2):
        print(f"| {p['pass']} | {pv:.2f} | {ps:.2f} | {ps / pv:.2f} | "
              f"{p['odometry_normalised']:.2f} | {p['corrected_normalised']:.2f} "
              f"| {p['ratio']:.2f} | {p['odometry_error_m']:.4f} | "
              f"{p['corrected_error_m']:.4f} | {p['localized_share']:.1%} |")
    print(f"\nPath {r['path_length_m']:.1f} m over {r['frames']} frames. "
          f"ATE RMSE: odometry {r['odometry_ate_rmse_m']:.4f} m, corrected "
          f"{r['corrected_ate_rmse_m']:.4f} m. RPE over 10 frames: odometry "
          f"{r['odometry_rpe10_m']:.4f} m / {math.degrees(r['odometry_rpe10_rad']):.2f} deg, "
          f"corrected {r['corrected_rpe10_m']:.4f} m / "
          f"{math.degrees(r['corrected_rpe10_rad']):.2f} deg.")


def robustness(r, out):
    lv = r["levels"]
    x = [l["level"] for l in lv]

    def replay(l, key):
        ps = l["passes"][1:]
        return sum(p[key] for p in ps) / len(ps)

    fig, a = plt.subplots(figsize=(6.8, 4.2))
    for variant, style in (("plain", "-"), ("clahe", "--")):
        tag = "" if variant == "plain" else ", CLAHE"
        a.semilogy(x, [max(1e-4, replay(l[variant], "odometry_error_m")) for l in lv],
                   "r" + style + "o", label="visual odometry" + tag)
        a.semilogy(x, [max(1e-4, replay(l[variant], "corrected_error_m")) for l in lv],
                   "b" + style + "o", label="topomap (corrected)" + tag)
    a.set_xlabel("water level (0 clear ... 4 very murky)")
    a.set_ylabel("mean position error, passes 2-3 (m)")
    a.legend(loc="upper left", fontsize=7)
    a.set_title("Robustness to underwater conditions")
    save(fig, out, "robustness")
    print("\n### Robustness\n")
    print("| level | CLAHE | key points / frame | odometry steps OK | VO error, passes 2-3 (m) "
          "| corrected (m) | corrected / VO | localised |")
    print("|---|---|---|---|---|---|---|---|")
    for l in lv:
        for variant in ("plain", "clahe"):
            v = l[variant]
            vo, co = replay(v, "odometry_error_m"), replay(v, "corrected_error_m")
            print(f"| {l['level']} | {'yes' if variant == 'clahe' else 'no'} "
                  f"| {v['mean_keypoints']:.0f} | {v['odometry_ok_share']:.1%} "
                  f"| {vo:.4f} | {co:.4f} | {co / vo if vo else 0:.2f} "
                  f"| {replay(v, 'localized_share'):.1%} |")


def fusion(r, out):
    fig, a = plt.subplots(figsize=(6.4, 4))
    for s, col in zip(r["sensors"], ("C0", "C1")):
        a.plot(s["accumulated_without_series"], "--", color=col,
               label=f"{s['sensor']} alone")
        a.plot(s["accumulated_with_series"], "-", color=col,
               label=f"{s['sensor']} in the fused map")
    a.set_xlabel("frame of the second pass")
    a.set_ylabel("accumulated position error (m)")
    a.set_title("Accumulated error without and with fusion (cf. Figs. 7, 8)")
    a.legend(fontsize=8)
    save(fig, out, "fusion")
    print("\n### Fusion (second paper, Tables I and II)\n")
    print("| sensor | trust | presented | nodes | compression | error without (m) "
          "| error with (m) | gain |")
    print("|---|---|---|---|---|---|---|---|")
    for name, (pres, nodes, comp, wo, w, g) in PAPER_FUSION.items():
        print(f"| paper: {name} | | {pres} | {nodes} | {comp:.1%} | {wo} | {w} | {g:.1%} |")
    for s in r["sensors"]:
        print(f"| topomap: {s['sensor']} | {s['trust']} | {s['presented_descriptors']} "
              f"| {s['nodes']} | {s['compression']:.1%} | "
              f"{s['accumulated_error_without_m']:.3f} | {s['accumulated_error_with_m']:.3f} "
              f"| {s['gain']:.1%} |")


def cost(r, out):
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    one = r["runs"][0]
    lat = one["latency_ms_vehicle1"]
    acc, total = [], 0.0
    for v in lat:
        total += v / 1000.0
        acc.append(total)
    a.plot(acc, "b-")
    a.set_xlabel("frame")
    a.set_ylabel("accumulated processing time (s)", color="b")
    a2 = a.twinx()
    a2.plot(one["nodes_vehicle1"], "g-", lw=0.8)
    a2.set_ylabel("nodes", color="g")
    a.set_title("Time as the map grows (cf. second paper, Fig. 11)")
    v = [x["vehicles"] for x in r["runs"]]
    b.plot(v, [x["frames_per_second"] for x in r["runs"]], "o-")
    b.set_xticks(v)
    b.set_xlabel("vehicles sharing one map")
    b.set_ylabel("frames per second, all vehicles")
    b.set_title("Throughput through gRPC (2 cores)")
    save(fig, out, "cost")
    print("\n### Cost\n")
    print("| vehicles | frames | frames/s (all) | latency p50 (ms) | p99 (ms) | final nodes |")
    print("|---|---|---|---|---|---|")
    for x in r["runs"]:
        print(f"| {x['vehicles']} | {x['frames']} | {x['frames_per_second']:.1f} | "
              f"{x['latency_p50_ms']:.1f} | {x['latency_p99_ms']:.1f} | {x['final_nodes']} |")


def quality(r, out):
    fig, a = plt.subplots(figsize=(4.5, 3.6))
    a.bar(["GCS (served map)", "k-means"], [r["gcs_mse"], r["kmeans_mse"]],
          color=["C0", "C7"])
    a.set_ylabel("mean squared quantisation error")
    a.set_title(f"{r['nodes']} centres, {r['descriptors']} descriptors")
    save(fig, out, "quality")
    print("\n### GCS quality\n")
    print(f"{r['frames']} frames, {r['descriptors']} SIFT descriptors, {r['nodes']} "
          f"nodes: GCS MSE {r['gcs_mse']:.0f}, k-means ({r['kmeans_iterations']} Lloyd "
          f"iterations, k-means++) {r['kmeans_mse']:.0f}, ratio {r['ratio']:.3f}.")


def nodes(r, out):
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    settings = r["settings"]
    per = r["frames_per_pass"]
    for i, st in enumerate(settings):
        n = st["nodes_per_frame"]
        a.semilogy(range(1, len(n) + 1), [max(1, v) for v in n],
                   color=f"C{i}", lw=1, label=st["name"])
    for p in range(1, r["loops"]):
        a.axvline(p * per, color="grey", lw=0.8, ls=":")
    a.set_xlabel("frames")
    a.set_ylabel("camera map nodes")
    a.set_title("Map size per GCS setting")
    a.legend(fontsize=7)
    passes = range(1, r["loops"] + 1)
    b.semilogy(passes, [max(1e-4, p["odometry_error_m"])
                        for p in settings[0]["passes"]],
               "k--o", label="visual odometry")
    for i, st in enumerate(settings):
        b.semilogy(passes, [max(1e-4, p["corrected_error_m"])
                            for p in st["passes"]],
                   "-o", color=f"C{i}", ms=4, label=st["name"])
    finish_error_axis(b, passes, "pass", "Corrected error per pass")
    save(fig, out, "nodes")
    print(f"\n### Nodes against accuracy ({r['size']} size, "
          f"{per} frames per pass)\n")
    print("| setting | insertion distance | lambda | max nodes | nodes after "
          "each pass | nodes / key points | VO error per pass (m) | corrected "
          "per pass (m) | localised, passes 2-3 | final map localises pass 1 "
          "| its error (m) | ms / frame |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for st in settings:
        g = st["gcs"]
        ps = st["passes"]
        replay = ps[1:] or ps
        loc = sum(p["localized_share"] for p in replay) / len(replay)
        counts = " / ".join(str(p["nodes"]) for p in ps)
        vo = " / ".join(f"{p['odometry_error_m']:.4f}" for p in ps)
        corrected = " / ".join(f"{p['corrected_error_m']:.4f}" for p in ps)
        print(f"| {st['name']} | {g['insertion_distance']:g} | {g['lambda']} "
              f"| {g['max_nodes'] or 'none'} | {counts} "
              f"| {st['nodes_per_keypoint']:.2%} | {vo} | {corrected} "
              f"| {loc:.1%} | {st['pass1_localized_share']:.1%} "
              f"| {st['pass1_localization_error_m']:.4f} "
              f"| {st['mean_latency_ms']:.0f} |")


def survey(r, out):
    import math
    t, o, c = r["truth_xy"], r["odometry_xy"], r["corrected_xy"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.4),
                               gridspec_kw={"width_ratios": [1.4, 1]})
    plot_trajectories(a, t, o, c)
    a.legend(loc="center", fontsize=8)  # between lanes 2 and 3
    a.set_title(f"Lawnmower survey flown {len(r['passes'])} times")
    lanes = r["lanes"]
    n = r["lanes_per_pass"]
    x = range(1, n + 1)
    for pas, style in ((1, "-o"), (2, "--s")):
        ls = [l for l in lanes if l["pass"] == pas]
        if not ls:
            continue
        name = "survey" if pas == 1 else "re-survey"
        b.semilogy(x, [max(1e-4, l["odometry_error_m"]) for l in ls],
                   "r" + style, label=f"visual odometry, {name}")
        b.semilogy(x, [max(1e-4, l["corrected_error_m"]) for l in ls],
                   "b" + style, label=f"topomap (corrected), {name}")
    finish_error_axis(b, x, "lane", "Error per lane")
    save(fig, out, "survey")
    print(f"\n### Survey (lawnmower, {r['size']} size, {r['image_width']} px, "
          f"level {r['level']})\n")
    print("| pass | lane | frames | VO (m) | corrected (m) | corrected / VO "
          "| localised | nodes added | nodes after the pass | nodes / key points |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for p in r["passes"]:
        for l in (l for l in lanes if l["pass"] == p["pass"]):
            print(f"| {l['pass']} | {l['lane']} | {l['frames']} "
                  f"| {l['odometry_error_m']:.4f} | {l['corrected_error_m']:.4f} "
                  f"| {l['ratio']:.2f} | {l['localized_share']:.1%} "
                  f"| {l['nodes_added']} | | |")
        print(f"| **{p['pass']}** | **all** | {p['frames']} "
              f"| {p['odometry_error_m']:.4f} | {p['corrected_error_m']:.4f} "
              f"| {p['ratio']:.2f} | {p['localized_share']:.1%} "
              f"| {p['nodes_added']} | {p['nodes']} "
              f"| {p['nodes_per_keypoint']:.2%} |")
    transit = r["transits"]
    tr = ""
    if transit:
        tr = (f" The transit home ({sum(x['frames'] for x in transit)} frames) "
              f"is in neither pass: VO {transit[0]['odometry_error_m']:.4f} m, "
              f"corrected {transit[0]['corrected_error_m']:.4f} m.")
    print(f"\nPath {r['path_length_m']:.1f} m over {r['frames']} frames "
          f"({r['lanes_per_pass']} lanes of {r['lane_length_m']:g} m, "
          f"{r['lane_spacing_m']:g} m apart, a frame every {r['step_m']:g} m)."
          f"{tr} ATE RMSE: odometry {r['odometry_ate_rmse_m']:.4f} m, "
          f"corrected {r['corrected_ate_rmse_m']:.4f} m. RPE over 10 frames: "
          f"odometry {r['odometry_rpe10_m']:.4f} m / "
          f"{math.degrees(r['odometry_rpe10_rad']):.2f} deg, corrected "
          f"{r['corrected_rpe10_m']:.4f} m / "
          f"{math.degrees(r['corrected_rpe10_rad']):.2f} deg.")

def spread(x, fmt="{:.2f}"):
    """A summary cell {min, median, max} as 'median (min-max)'."""
    if x is None:
        return "-"
    return (fmt.format(x["median"]) + " (" + fmt.format(x["min"]) + "-" +
            fmt.format(x["max"]) + ")")


# The generalise summary's columns: (header, summary field, format). A new
# metric (a tracking state share, say) is one more row here and one more
# Column in eval/generalise_experiment.cc.
GENERALISE_COLUMNS = [
    ("service, last pass (m)", "pass{last}_service_error_m", "{:.2f}"),
    ("service VO alone (m)", "pass{last}_odometry_error_m", "{:.2f}"),
    ("plain chain (m)", "pass{last}_reference_error_m", "{:.2f}"),
    ("revisits localised", "revisit_localized_share", "{:.0%}"),
    ("frames lost", "lost_share", "{:.0%}"),
    ("relocalised", "relocalized", "{:.0f}"),
    ("Localize OK", "localize_ok_share", "{:.0%}"),
    ("largest OK error (m)", "localize_max_ok_error_m", "{:.2f}"),
    ("key points, min", "keypoints_min", "{:.0f}"),
]


def generalise(r, out):
    scenes, summary = r["scenes"], r["summary"]
    last = max(len(s["passes"]) for s in scenes)
    steps = sorted({row["step_fraction"] for row in summary})
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, step in enumerate(steps):
        rows = [x for x in summary if x["step_fraction"] == step]
        levels = [x["level"] + 0.08 * k for x in rows]
        for field, style, label in (
                (f"pass{last}_service_error_m", "o-", "topomap"),
                (f"pass{last}_reference_error_m", "s--", "plain chain")):
            med = [x[field]["median"] for x in rows]
            lo = [x[field]["median"] - x[field]["min"] for x in rows]
            hi = [x[field]["max"] - x[field]["median"] for x in rows]
            ax.errorbar(levels, med, yerr=[lo, hi], fmt=style, capsize=3,
                        label=f"{label}, step {step:.0%}")
    ax.set_yscale("symlog", linthresh=0.1)
    finish_error_axis(ax, sorted({x["level"] for x in summary}),
                      "water level", f"Scene family: pass {last}, median "
                      "and spread over seeds and seabeds")
    save(fig, out, "generalise")

    print(f"\n### Generalisation ({r['size']} size, {len(scenes)} scenes, "
          f"{r['metres_per_pixel'] * 100:g} cm/px, {r['seabed_side_m']:g} m "
          f"seabed, {r['loop_length_m']:g} m lap x {r['loops']}, altimeter "
          f"{'sent' if r['send_altimeter'] else 'not sent'})\n")
    print("Median (min-max) over seeds, seabeds and turn rates; pass "
          f"{last} for the errors.\n")
    print("| level | step | scenes | " +
          " | ".join(h for h, _, _ in GENERALISE_COLUMNS) + " |")
    print("|---|---|---|" + "---|" * len(GENERALISE_COLUMNS))
    for x in summary:
        cells = [spread(x.get(f.format(last=last)), fmt)
                 for _, f, fmt in GENERALISE_COLUMNS]
        print(f"| {x['level']} | {x['step_fraction']:.0%} | {x['scenes']} | "
              + " | ".join(cells) + " |")
    print("\nPer scene: mean position error per pass (m), service / its VO "
          "alone / plain chain.\n")
    print("| seabed | seed | level | step | turn (deg) | service | VO | plain "
          "| revisits localised | Localize OK / NOT_FOUND | largest OK "
          "error (m) | key points min / median |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for s in scenes:
        def per_pass(field):
            return " / ".join(f"{p[field]:.2f}" for p in s["passes"])
        loc = s["localize"]
        print(f"| {s['seabed']} | {s['seed']} | {s['level']} | "
              f"{s['step_fraction']:.0%} | {s['max_turn_deg']:.1f} | "
              f"{per_pass('service_error_m')} | "
              f"{per_pass('odometry_error_m')} | "
              f"{per_pass('reference_error_m')} | "
              f"{s['revisit_localized_share']:.0%} | {loc['ok']} / "
              f"{loc['not_found']} | {loc['max_ok_error_m']:.2f} | "
              f"{s['keypoints_min']:.0f} / {s['keypoints_median']:.0f} |")


def main():
    src, out = sys.argv[1], sys.argv[2]
    os.makedirs(out, exist_ok=True)
    loop_r = load(src, "loop")
    if loop_r:
        growth(loop_r, out)
        loop(loop_r, out)
    for name, fn in (("robustness", robustness), ("fusion", fusion),
                     ("cost", cost), ("quality", quality), ("nodes", nodes),
                     ("survey", survey), ("generalise", generalise)):
        r = load(src, name)
        if r:
            fn(r, out)


if __name__ == "__main__":
    main()
