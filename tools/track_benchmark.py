#!/usr/bin/env python3
"""The tracking benchmark of the README (issue 5): paper B Table 2 on generated belt tracks.

For every belt speed (2, 6, 10, 14 cm/s) and seed, `graspd track-gen` writes a 10 s track with
the mid-run disturbance, 3 mm noise, 3 % wrong detections and 5 % dropped frames; `graspd track
--compare --horizon 1` scores every filter; the particle filter also runs with other
likelihoods and variants (`--config` files with a `[tracking]` section). Prints Markdown tables
of the mean MSE over the seeds, and writes every number as JSON.

    cargo build --release && python3 tools/track_benchmark.py [--seeds 20] [--out bench.json]

Standard library only.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

SPEEDS = [0.02, 0.06, 0.10, 0.14]
FILTERS = ["pf", "kf", "fir", "avg", "median", "linfit", "kf-lf"]
PAPER = {  # paper B Table 2: (filter MSE, prediction MSE), m²
    "pf": (7.1537e-6, 1.1356e-4),
    "kf": (7.2296e-6, 1.8455e-4),
    "fir": (4.9e-3, None),
    "avg": (8.1293e-6, None),
    "median": (1.0993e-5, None),
    "linfit": (6.9699e-6, None),
    "kf-lf": (None, 3.3175e-4),
}
# Particle filter variants: label -> [tracking] overrides (the rest: config/sim.toml defaults).
PF_VARIANTS = {
    "default": {},
    "gaussian": {"likelihood": '"gaussian"'},
    "mixture": {"likelihood": '"mixture"'},
    "bootstrap": {"pf_variant": '"bootstrap"'},
    "paper": {"pf_variant": '"bootstrap"', "likelihood": '"gaussian"', "resampling": '"multinomial"'},
}


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr}")
    return r.stdout


def fmt(v):
    return "-" if v is None else f"{v:.3e}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--graspd", default="target/release/graspd")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--particles", type=int, default=None)
    ap.add_argument("--variants", default=",".join(PF_VARIANTS))
    ap.add_argument("--out", default=None, help="write all numbers as JSON here")
    args = ap.parse_args()
    if not os.path.exists(args.graspd):
        sys.exit(f"{args.graspd} not found: run `cargo build --release` first")
    variants = args.variants.split(",")
    # results[variant][speed][filter] = list of (filter MSE, prediction MSE) over seeds
    results = {v: {s: {} for s in SPEEDS} for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        configs = {}
        for v in variants:
            path = os.path.join(tmp, f"{v}.toml")
            with open(path, "w") as f:
                f.write("[tracking]\n")
                for k, val in PF_VARIANTS[v].items():
                    f.write(f"{k} = {val}\n")
            configs[v] = path
        for speed in SPEEDS:
            for seed in range(1, args.seeds + 1):
                track = os.path.join(tmp, "track.csv")
                run([args.graspd, "track-gen", "--speed", str(speed), "--duration",
                     str(args.duration), "--seed", str(seed), "--out", track])
                for v in variants:
                    cmd = [args.graspd, "track", "--input", track, "--compare", "--horizon", "1",
                           "--config", configs[v], "--seed", str(seed)]
                    if args.particles:
                        cmd += ["--particles", str(args.particles)]
                    out = json.loads(run(cmd).strip().splitlines()[-1])
                    for f in out["filters"]:
                        if v != "default" and f["filter"] != "pf":
                            continue
                        results[v][speed].setdefault(f["filter"], []).append(
                            (f["filter_mse"], f["prediction_mse"]))
            print(f"speed {speed} m/s done", file=sys.stderr)

    def mean(v, speed, filt, i):
        vals = [x[i] for x in results[v][speed].get(filt, []) if x[i] is not None]
        return statistics.fmean(vals) if vals else None

    print(f"Mean MSE (m², x and y) over {args.seeds} seeds per speed, vs ground truth, "
          f"1 s prediction, first 1 s left out.\n")
    print("| filter | " + " | ".join(f"{s*100:.0f} cm/s filter | {s*100:.0f} cm/s pred." for s in SPEEDS)
          + " | paper B filter | paper B pred. |")
    print("|---" * (3 + 2 * len(SPEEDS)) + "|")
    for filt in FILTERS:
        cells = []
        for s in SPEEDS:
            cells += [fmt(mean("default", s, filt, 0)), fmt(mean("default", s, filt, 1))]
        pf, pp = PAPER[filt]
        print(f"| {filt} | " + " | ".join(cells) + f" | {fmt(pf)} | {fmt(pp)} |")
    print()
    print("Particle filter variants (filter MSE / prediction MSE):\n")
    print("| PF variant | " + " | ".join(f"{s*100:.0f} cm/s" for s in SPEEDS) + " |")
    print("|---" * (1 + len(SPEEDS)) + "|")
    for v in variants:
        cells = [f"{fmt(mean(v, s, 'pf', 0))} / {fmt(mean(v, s, 'pf', 1))}" for s in SPEEDS]
        print(f"| {v} | " + " | ".join(cells) + " |")
    print()
    wins = []
    for s in SPEEDS:
        pf, kf = mean("default", s, "pf", 1), mean("default", s, "kf", 1)
        seeds_won = sum(1 for a, b in zip(results["default"][s]["pf"], results["default"][s]["kf"])
                        if a[1] < b[1])
        wins.append(pf < kf)
        print(f"{s*100:.0f} cm/s: default PF prediction MSE {pf:.3e} vs KF {kf:.3e} "
              f"({pf/kf:.2f}x; PF better on {seeds_won}/{args.seeds} seeds)")
    print("default PF beats KF at every speed:", all(wins))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({v: {str(s): results[v][s] for s in SPEEDS} for v in variants}, f)


if __name__ == "__main__":
    main()
