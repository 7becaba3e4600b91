#!/usr/bin/env python3
"""Seeded target-approach runs through `traverse track`: ours against OpenCV's CSRT and KCF.

For each seed: `traverse simulate --scenario target-approach --seed S`, then
`traverse track` with each tracker (the designation and the motion estimate,
dead reckoning, are the same for all), and the errors against ground truth
from each track.json. Prints a Markdown table per tracker and a summary
(docs/tracking.md shows one).

  scripts/tracking_runs.py --traverse build/release/traverse --seeds 1-20 --work /tmp/tracking-runs
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time


def seeds_from(text):
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def run(cmd):
    t0 = time.monotonic()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr.strip()}")
    return time.monotonic() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--traverse", default="build/release/traverse")
    ap.add_argument("--seeds", default="1-20")
    ap.add_argument("--work", default="/tmp/tracking-runs")
    ap.add_argument("--trackers", default="traverse,csrt,kcf")
    ap.add_argument("--threads", default="2")
    ap.add_argument("--resolution", default="", help="e.g. 1024x768 (default: the scenario's 640x480)")
    args = ap.parse_args()
    trackers = args.trackers.split(",")
    os.makedirs(args.work, exist_ok=True)
    rows = {t: [] for t in trackers}
    for seed in seeds_from(args.seeds):
        ds = os.path.join(args.work, f"seed{seed:02d}")
        if not os.path.exists(os.path.join(ds, "dataset.json")):
            cmd = [args.traverse, "simulate", "--scenario", "target-approach", "--seed", str(seed), "--out", ds,
                   "--threads", args.threads, "--quiet"]
            if args.resolution:
                cmd += ["--resolution", args.resolution]
            sim_s = run(cmd)
            print(f"seed {seed}: simulated in {sim_s:.0f} s", file=sys.stderr)
        for t in trackers:
            ws = os.path.join(args.work, f"seed{seed:02d}-{t}")
            run([args.traverse, "track", ds, "--out", ws, "--tracker", t, "--quiet"])
            with open(os.path.join(ws, "track.json"), encoding="utf-8") as f:
                s = json.load(f)["summary"]
            rows[t].append((seed, s))
            print(f"seed {seed} {t}: final {s['final_px_error']:.2f} px {100 * s['final_3d_error_m']:.1f} cm, "
                  f"max {s['max_px_error']:.1f} px, lost {s['lost_frames']}", file=sys.stderr)
    for t in trackers:
        print(f"\n### {t}\n")
        print("| seed | frames | final px | final 3D [cm] | max px | lost frames | fallback frames | ms/update |")
        print("|---|---|---|---|---|---|---|---|")
        for seed, s in rows[t]:
            print(f"| {seed} | {s['frames']} | {s['final_px_error']:.2f} | {100 * s['final_3d_error_m']:.2f} | "
                  f"{s['max_px_error']:.1f} | {s['lost_frames']} | {s['frames_with_fallback']} | "
                  f"{s['mean_update_ms']:.1f} |")
    print("\n| tracker | runs | median final px | worst final px | median final 3D [cm] | worst final 3D [cm] | "
          "runs with lost frames | runs final ≤ 1 px and ≤ 1 cm |")
    print("|---|---|---|---|---|---|---|---|")
    for t in trackers:
        r = [s for _, s in rows[t]]
        px = [s["final_px_error"] for s in r]
        e3 = [100 * s["final_3d_error_m"] for s in r]
        lost = sum(1 for s in r if s["lost_frames"] > 0)
        good = sum(1 for s in r if s["final_px_error"] <= 1.0 and s["final_3d_error_m"] <= 0.01 and s["lost_frames"] == 0)
        print(f"| {t} | {len(r)} | {statistics.median(px):.2f} | {max(px):.2f} | {statistics.median(e3):.2f} | "
              f"{max(e3):.2f} | {lost} | {good} |")


if __name__ == "__main__":
    main()
