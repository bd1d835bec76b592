#!/usr/bin/env python3
"""The merge engine's figures over many seeds, both benchmarks, one table each.

    python3 benches/merge_campaign.py [--mrmap target/release/mrmap] [--synthetic 9-16]
        [--logs 5-8] [--floorplans 5-6] [--out DIR] [--] [extra evaluate-merge flags]

Runs `mrmap evaluate-merge` on the synthetic harness (views cut out of the shared maps), on the
real-map benchmark (`--logs ../shared/data/laser`) and on the simulator's tours
(`--floorplans ../shared/data/maps`) for each seed of the given ranges (an empty range skips a
benchmark), keeps each run's JSON in DIR, and sums the cases per group:
- synthetic: bands `>=40%` and `20-40%`, with `rate*` (the share of successes among the cases a
  map-only method can decide) and the different places;
- real and tours: `>=30%`, `10-30%`, `0-10%`, broken cases apart, different buildings;
wrong merges everywhere (those in the right place, within 5 degrees and 10 cells, counted apart)
and the median time per pair. The held-out seeds are the defaults: tune on others.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys


def seeds(text):
    if not text:
        return []
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def run(mrmap, args, json_path):
    if not os.path.exists(json_path):
        subprocess.run(
            [mrmap, "evaluate-merge", *args, "--json", json_path + ".part"],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.replace(json_path + ".part", json_path)
    with open(json_path) as f:
        return json.load(f)["cases"]


def synthetic_group(case):
    band = case["band"]
    if band.startswith("different"):
        return "different"
    return "20-40%" if band == "20-40%" else ">=40%"


def real_group(case):
    band = case["band"]
    if band.startswith("different"):
        return "different"
    if case.get("broken"):
        return "broken"
    return {"0-10%": "0-10%", "10-30%": "10-30%"}.get(band, ">=30%")


def table(title, cases, group_of, decidable):
    groups = {}
    for c in cases:
        groups.setdefault(group_of(c), []).append(c)
    print(title)
    print(f"{'group':12} {'cases':>6} {'success':>8} {'wrong':>6} {'near':>5} {'rate':>7} {'rate*':>7}")
    for name in sorted(groups):
        g = groups[name]
        ok = sum(c["outcome"] == "success" for c in g)
        wrong = sum(c["outcome"] == "wrong_merge" for c in g)
        near = sum(c["outcome"] == "wrong_merge" and c.get("near_miss") for c in g)
        if name == "different":
            rate = 1 - sum(c["outcome"] != "refused" for c in g) / len(g)
        else:
            rate = ok / len(g)
        d = [c for c in g if decidable(c)]
        star = sum(c["outcome"] == "success" for c in d) / len(d) if d else float("nan")
        print(f"{name:12} {len(g):6} {ok:8} {wrong:6} {near:5} {100 * rate:6.1f}% {100 * star:6.1f}%")
    times = [c["millis"] for c in cases]
    print(f"median time per pair: {statistics.median(times):.1f} ms over {len(times)} pairs\n")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mrmap", default="target/release/mrmap")
    p.add_argument("--synthetic", default="9-16")
    p.add_argument("--logs", default="5-8")
    p.add_argument("--floorplans", default="")
    p.add_argument("--data", default="../shared/data")
    p.add_argument("--out", default="target/merge-campaign")
    p.add_argument("extra", nargs="*")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    runs = [
        ("synthetic", a.synthetic, [], synthetic_group, lambda c: not c.get("indistinguishable")),
        ("logs", a.logs, ["--logs", os.path.join(a.data, "laser")], real_group, lambda c: True),
        ("floorplans", a.floorplans, ["--floorplans", os.path.join(a.data, "maps")], real_group, lambda c: True),
    ]
    for name, rng, args, group_of, decidable in runs:
        cases = []
        for s in seeds(rng):
            path = os.path.join(a.out, f"{name}-{s}.json")
            cases += run(a.mrmap, [*args, "--seed", str(s), *a.extra], path)
        if cases:
            table(f"{name}, seeds {rng}", cases, group_of, decidable)
    return 0


if __name__ == "__main__":
    sys.exit(main())
