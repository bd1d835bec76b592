#!/usr/bin/env python3
"""The m-explore merge pipeline on the pairs of mrmap's real-map benchmark, judged as mrmap is.

    mrmap evaluate-merge --logs ../shared/data/laser --seed S --save-cases DIR --json ours.json
    python3 benches/mexplore_compare.py DIR [--ours ours.json] [--tool ../shared/tools/mexplore_merge.py]

DIR holds the piece maps (map_server YAML + PGM) and cases.json. Each pair goes through
`mexplore_merge.merge_pair` (features + RANSAC, as m-explore's combine_grids), one thread. Its
transform (pixel frame of B to pixel frame of A, rows counted up as in the ROS grid frame) is
turned into metres and judged like mrmap's: a success is within 1 degree, and within 3 cells of
the coarser map where B's known centroid lands. Pairs of different buildings must not be placed.
With --ours, mrmap's figures on the same pairs are printed beside, with the ratio of median times.
With --mrmap BIN, each pair is also aligned by `BIN merge` right after m-explore's turn on it, one
pair at a time, with MRMAP_THREADS=1 and then with every core (--threads), so that both mergers'
times are measured pair by pair under the same conditions; the ratios of median times follow.
Needs numpy, opencv-python-headless<5 and PyYAML (the shared tool's README line).
"""
import argparse
import importlib.util
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml


def load_tool(path):
    spec = importlib.util.spec_from_file_location("mexplore_merge", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def map_meta(yaml_path):
    with open(yaml_path) as f:
        meta = yaml.safe_load(f)
    image = os.path.join(os.path.dirname(yaml_path), meta["image"])
    origin = meta["origin"]
    if abs(origin[2]) > 1e-12:
        sys.exit(f"{yaml_path}: a rotated origin is not handled")
    return image, float(meta["resolution"]), (float(origin[0]), float(origin[1]))


def judge(res, a_meta, b_meta, case):
    """(rotation error deg, translation error m at B's centroid) of m-explore's transform."""
    _, ra, (oax, oay) = a_meta
    _, rb, (obx, oby) = b_meta
    ag = res["A_grid_frame"]
    cx, cy = case["b_centre"]
    col, row = (cx - obx) / rb - 0.5, (cy - oby) / rb - 0.5
    ca = ag[0][0] * col + ag[0][1] * row + ag[0][2]
    rwa = ag[1][0] * col + ag[1][1] * row + ag[1][2]
    found = (oax + (ca + 0.5) * ra, oay + (rwa + 0.5) * ra)
    theta = math.atan2(ag[1][0], ag[0][0])
    tx, ty, tt = case["truth"]
    truth = (tx + math.cos(tt) * cx - math.sin(tt) * cy, ty + math.sin(tt) * cx + math.cos(tt) * cy)
    rot = abs((theta - tt + math.pi) % (2 * math.pi) - math.pi)
    return math.degrees(rot), math.hypot(found[0] - truth[0], found[1] - truth[1])


def mrmap_millis(binary, folder, case, threads):
    """The alignment time (ms) that `mrmap merge` reports for one pair, loading excluded."""
    with tempfile.TemporaryDirectory() as tmp:
        report = os.path.join(tmp, "merge.json")
        done = subprocess.run(
            [binary, "merge", os.path.join(folder, case["a"]), os.path.join(folder, case["b"]),
             "--out", os.path.join(tmp, "merged.yaml"), "--json", report],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "MRMAP_THREADS": str(threads)},
        )
        # Exit code 3: a map was left out (the pair refused), its report written all the same.
        if done.returncode not in (0, 3):
            sys.exit(f"{binary} merge {case['a']} {case['b']}: {done.stderr.strip()}")
        with open(report) as f:
            return json.load(f)["pairs"][0]["millis"]


def table(title, rows, key):
    groups = sorted(set(key(r) for r in rows))
    print(f"{title:<20} {'cases':>5} {'success':>7} {'wrong':>5} {'refused':>7} {'rate':>7} {'median ms':>9}")
    for g in groups:
        sel = [r for r in rows if key(r) == g]
        n = len(sel)
        ok = sum(r["outcome"] == "success" for r in sel)
        wrong = sum(r["outcome"] == "wrong_merge" for r in sel)
        refused = n - ok - wrong
        rate = (refused if g == "different buildings" else ok) / max(n, 1)
        med = statistics.median(r["millis"] for r in sel) if sel else 0.0
        print(f"{g:<20} {n:>5} {ok:>7} {wrong:>5} {refused:>7} {100 * rate:>6.1f}% {med:>9.1f}")
    print()


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", help="the folder of `mrmap evaluate-merge --logs … --save-cases`")
    ap.add_argument("--tool", default=os.path.join(here, "..", "..", "shared", "tools", "mexplore_merge.py"))
    ap.add_argument("--ours", help="mrmap's --json of the same run, to print beside")
    ap.add_argument("--json", help="write m-explore's outcome per case here")
    ap.add_argument("--mrmap", help="an mrmap binary: time its alignment of each pair beside m-explore's")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1,
                    help="with --mrmap: its second timing's MRMAP_THREADS (default: the cores)")
    ap.add_argument("--confidence", type=float, default=1.0,
                    help="m-explore's estimation_confidence (its default 1.0)")
    args = ap.parse_args()
    tool = load_tool(args.tool)
    tool.cv2.setNumThreads(1)
    with open(os.path.join(args.cases, "cases.json")) as f:
        cases = json.load(f)
    rows = []
    for case in cases:
        if case["broken"]:
            continue
        a_meta = map_meta(os.path.join(args.cases, case["a"]))
        b_meta = map_meta(os.path.join(args.cases, case["b"]))
        ga, gb = tool.load_grid(a_meta[0]), tool.load_grid(b_meta[0])
        started = time.perf_counter()
        try:
            res, _ = tool.merge_pair(ga, gb, confidence=args.confidence, want_compose=False)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
            # The pipeline gives up on some pairs with an exception (a singular matrix when its
            # transforms degenerate): for it, that pair is not placed.
            res = {"success": False, "time_total_estimation_s": time.perf_counter() - started,
                   "error": f"{type(e).__name__}: {e}"}
        row = {"a": case["a"], "b": case["b"], "band": case["band"], "building": case["building"],
               "millis": 1e3 * res["time_total_estimation_s"], "placed": res["success"]}
        if "error" in res:
            row["tool_error"] = res["error"]
        if not res["success"]:
            row["outcome"] = "refused"
        elif case["truth"] is None:
            row["outcome"] = "wrong_merge"
        else:
            rot, trans = judge(res, a_meta, b_meta, case)
            row.update(rotation_error_deg=rot, translation_error_m=trans)
            row["outcome"] = "success" if rot <= 1.0 and trans <= 3.0 * case["cell"] else "wrong_merge"
        if args.mrmap:
            for threads in sorted({1, args.threads}):
                row[f"mrmap_millis_{threads}"] = mrmap_millis(args.mrmap, args.cases, case, threads)
        rows.append(row)
    print(f"m-explore pipeline (features + RANSAC, confidence {args.confidence}), on the pairs whose SLAM maps hold:")
    errors = [r for r in rows if "tool_error" in r]
    if errors:
        print(f"({len(errors)} pairs where the pipeline raised, counted as refused: "
              f"{errors[0]['tool_error']}, …)")
    table("band", rows, lambda r: r["band"])
    table("building", rows, lambda r: "different buildings" if r["band"] == "different buildings" else r["building"])
    theirs_ms = statistics.median(r["millis"] for r in rows)
    if args.ours:
        with open(args.ours) as f:
            ours = [c for c in json.load(f)["cases"] if not c["broken"]]
        print("mrmap, the same pairs:")
        table("band", ours, lambda r: r["band"])
        ours_ms = statistics.median(r["millis"] for r in ours)
        print(f"median time per pair: mrmap {ours_ms:.1f} ms, m-explore {theirs_ms:.1f} ms "
              f"(mrmap / m-explore = {ours_ms / theirs_ms:.2f})")
    if args.mrmap:
        for threads in sorted({1, args.threads}):
            ours_ms = statistics.median(r[f"mrmap_millis_{threads}"] for r in rows)
            print(f"pair by pair, {threads} thread(s): mrmap {ours_ms:.1f} ms, m-explore {theirs_ms:.1f} ms "
                  f"(mrmap / m-explore = {ours_ms / theirs_ms:.2f})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
