#!/usr/bin/env python3
"""The simulator's scenarios over many seeds: each robot's SLAM and the global map, one table.

    python3 benches/sim_worlds.py [--mrmap target/release/mrmap] [--seeds 1-6]
        [--out DIR] [--jobs N] [worlds/A.toml ...]

Runs `mrmap run` on each scenario (default: every `worlds/*.toml`) at each seed, keeps each run's
`report.json` in DIR (a run already there is read, not run again), and prints per scenario:
- per robot, its ATE (mean and worst over the seeds), its mean heading error, and its own map's
  occupied F1 at one cell (mean and worst);
- the pairs the exchange aligned, and how far their transforms lie from the truth (rotation and
  translation, mean and worst): a map turned by a few tenths of a degree barely moves an ATE but
  costs the global map's F1;
- the global map's occupied F1 at one cell (mean and worst), and at how many seeds it reaches
  0.96.
One seed says little: on classroom-three the global F1 ranges 0.947-0.971 over seeds 1-6, and
only the default seed reaches 0.96. Compare a change with its baseline over the same seeds
(`--mrmap` another build, `--out` another folder).
"""
import argparse
import concurrent.futures
import glob
import json
import os
import statistics
import subprocess
import sys


def seeds(text):
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def run(mrmap, world, seed, out):
    """The report of `world` at `seed`, run into `out` unless it is there already."""
    report = os.path.join(out, "report.json")
    if not os.path.exists(report):
        # mrmap writes its outputs atomically: a run cut short leaves no report behind.
        subprocess.run(
            [mrmap, "run", world, "--seed", str(seed), "--quiet", "--out", out],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
    with open(report) as f:
        return json.load(f)


def f1(score):
    return score["occupied_tol1"]["f1"]


def summary(name, reports):
    lines = [f"{name} ({len(reports)} seeds)"]
    robots = {}
    for report in reports:
        for robot in report["robots"]:
            robots.setdefault(robot["name"], []).append(robot)
    for robot, runs in robots.items():
        ates = [r["slam"]["ate"]["rmse_m"] for r in runs if r["slam"].get("ate")]
        headings = [r["slam"]["ate"]["mean_rotation_deg"] for r in runs if r["slam"].get("ate")]
        own = [f1(r["map"]) for r in runs]
        ate = (
            f"ATE mean {statistics.mean(ates):.4f} worst {max(ates):.4f} m, "
            f"heading {statistics.mean(headings):.2f} deg"
            if ates
            else "no ATE"
        )
        lines.append(
            f"  {robot:10} {ate}, own map F1 mean {statistics.mean(own):.3f} worst {min(own):.3f}"
        )
    merges = [m for r in reports for m in r.get("merges", [])]
    aligned = [m for m in merges if m.get("rotation_error_deg") is not None]
    if merges:
        line = f"  merges     {len(aligned)} of {len(merges)} pairs aligned"
        if aligned:
            rotation = [m["rotation_error_deg"] for m in aligned]
            translation = [m["translation_error_m"] for m in aligned]
            line += (
                f", rotation error mean {statistics.mean(rotation):.3f} worst {max(rotation):.3f}"
                f" deg, translation mean {statistics.mean(translation):.4f}"
                f" worst {max(translation):.4f} m"
            )
        lines.append(line)
    globals_ = [f1(r["global"]["map"]) for r in reports if r.get("global")]
    if globals_:
        reached = sum(g >= 0.96 for g in globals_)
        lines.append(
            f"  global     F1 mean {statistics.mean(globals_):.4f} worst {min(globals_):.4f}, "
            f">= 0.96 at {reached} of {len(globals_)} seeds"
        )
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("worlds", nargs="*")
    parser.add_argument("--mrmap", default="target/release/mrmap")
    parser.add_argument("--seeds", default="1-6")
    parser.add_argument("--out", default="sim-worlds-out")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    worlds = args.worlds or sorted(glob.glob("worlds/*.toml"))
    if not worlds:
        sys.exit("sim_worlds.py: no scenario given and no worlds/*.toml here")
    if not os.path.exists(args.mrmap):
        sys.exit(f"sim_worlds.py: {args.mrmap}: no such build (cargo build --release)")
    jobs = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for world in worlds:
            name = os.path.splitext(os.path.basename(world))[0]
            for seed in seeds(args.seeds):
                out = os.path.join(args.out, f"{name}-{seed}")
                jobs[(name, seed)] = pool.submit(run, args.mrmap, world, seed, out)
        failed = False
        for world in worlds:
            name = os.path.splitext(os.path.basename(world))[0]
            reports = []
            for seed in seeds(args.seeds):
                try:
                    reports.append(jobs[(name, seed)].result())
                except subprocess.CalledProcessError as e:
                    why = (e.stderr or "").strip().splitlines()
                    print(
                        f"{name} seed {seed}: mrmap failed ({e.returncode})"
                        + (f": {why[-1]}" if why else ""),
                        file=sys.stderr,
                    )
                    failed = True
            if reports:
                print(summary(name, reports))
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
