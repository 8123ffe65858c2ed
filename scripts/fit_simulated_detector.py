#!/usr/bin/env python3
"""Fit `[detector.simulated]` to the shipped SSD's measurements on real elephants.

Reads the calibration table (one row per ground-truth box per measured configuration: view,
box size in network pixels, detected at IoU 0.5 / 0.3, score) and writes

- `plugins/ehc_detector/calibration/ssd_mobilenet_v2_coco_quant.toml`: the fitted
  `[detector.simulated]` per-view parameters (the values `configs/default.toml` and
  `SimulatedDetectorConfig::default()` carry);
- `plugins/ehc_detector/calibration/ssd_mobilenet_v2_coco_quant_bins.csv`: the measurements the
  fit was made on, reduced to counts per view and 4-pixel size bin (boxes, found at IoU 0.3 and
  0.5, score levels), so a test can check the model against them without the table.

The rows used are the six-tile pass (`all-tiles`, the pass the drone flies) of the `stretch`,
`native` and `letterbox` variants: each is the same photograph at another scale with native pixel
detail. `crop` (x2 upsampling) is left out: its pixels carry half the detail a camera's would at
that size. Boxes of 200 network pixels and more are left out too (see MAX_NET_PX).

The model fitted per view (stdlib only: maximum likelihood by Nelder-Mead):

- found (a detection at IoU >= 0.3):  p(s) = p_max * logistic(ln(s / size_50_px) / size_log_width)
- loose (IoU 0.3-0.5, of found):      loose_share_at_64px + loose_share_per_doubling * log2(s / 64),
                                       clamped to 0..1
- score level k (logit k * step):     logit ~ Normal(a + b * log2(s / 64), sd), rounded to the
                                       nearest level, truncated to k >= 0 (the 0.5 threshold)

Views without a measured box above 24 px (nadir_survey) take the oblique fit: that is stated in
the output.

Usage: scripts/fit_simulated_detector.py [--csv PATH] [--out-dir DIR]
(default CSV: shared/data/detector-calibration/ssd_mobilenet_v2_real_elephants.csv in the folder that
holds the checkout, or in one above it).
"""
import argparse
import csv
import math
import os
import sys
import tempfile

VIEWS = ["ground_photo", "oblique_aerial", "nadir_survey"]
VARIANTS = {"stretch", "native", "letterbox"}
PASS = "all-tiles"
# Boxes at least this large (network pixels, 2/3 of a tile's side) rarely lie whole in one tile:
# the six-tile pass then measures the tiling (parts in several tiles, merged), which the simulator
# reproduces itself by seeing each tile's part. They are left out of the fit and the bins.
MAX_NET_PX = 200.0
BIN_PX = 4.0
# The quantised network's score levels: round(256 * logistic(k * step)) / 256.
SCORE_DENOMINATOR = 256.0


def logistic(x):
    if x < -60:
        return 0.0
    return 1.0 / (1.0 + math.exp(-x))


def norm_cdf(x):
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def nelder_mead(f, x0, step, iterations=4000, tol=1e-9):
    n = len(x0)
    simplex = [list(x0)]
    for i in range(n):
        x = list(x0)
        x[i] += step[i]
        simplex.append(x)
    values = [f(x) for x in simplex]
    for _ in range(iterations):
        order = sorted(range(n + 1), key=lambda i: values[i])
        simplex = [simplex[i] for i in order]
        values = [values[i] for i in order]
        if abs(values[-1] - values[0]) < tol:
            break
        centroid = [sum(simplex[i][j] for i in range(n)) / n for j in range(n)]
        worst = simplex[-1]
        reflect = [centroid[j] + (centroid[j] - worst[j]) for j in range(n)]
        fr = f(reflect)
        if fr < values[0]:
            expand = [centroid[j] + 2.0 * (centroid[j] - worst[j]) for j in range(n)]
            fe = f(expand)
            simplex[-1], values[-1] = (expand, fe) if fe < fr else (reflect, fr)
        elif fr < values[-2]:
            simplex[-1], values[-1] = reflect, fr
        else:
            contract = [centroid[j] + 0.5 * (worst[j] - centroid[j]) for j in range(n)]
            fc = f(contract)
            if fc < values[-1]:
                simplex[-1], values[-1] = contract, fc
            else:
                best = simplex[0]
                simplex = [best] + [[best[j] + 0.5 * (x[j] - best[j]) for j in range(n)] for x in simplex[1:]]
                values = [values[0]] + [f(x) for x in simplex[1:]]
    best = min(range(n + 1), key=lambda i: values[i])
    return simplex[best], values[best]


def read_rows(path):
    rows = []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        needed = {"variant", "pass", "view", "net_px", "detected_iou05", "detected_iou03", "score"}
        missing = needed - set(reader.fieldnames or [])
        if missing:
            sys.exit(f"{path}: line 1: missing columns {sorted(missing)}")
        for line, r in enumerate(reader, start=2):
            if r["variant"] not in VARIANTS or r["pass"] != PASS:
                continue
            if float(r["net_px"] or "nan") >= MAX_NET_PX:
                continue
            if r["view"] not in VIEWS:
                sys.exit(f"{path}: line {line}: unknown view {r['view']!r}")
            try:
                s = float(r["net_px"])
                d05 = int(r["detected_iou05"])
                d03 = int(r["detected_iou03"])
                score = float(r["score"]) if r["score"] else None
            except ValueError as e:
                sys.exit(f"{path}: line {line}: {e}")
            if d05 and not d03:
                sys.exit(f"{path}: line {line}: detected at IoU 0.5 but not at 0.3")
            rows.append((r["view"], s, d03, d05, score))
    return rows


def fit_score_step(scores):
    """The logit step of the quantised score levels: least squares of logit(level) on k."""
    levels = sorted({s for s in scores if s < 0.999})
    logits = [math.log(s / (1 - s)) for s in levels]
    # Level k is the k-th distinct value seen; levels above ~0.97 merge in 1/256 rounding.
    pairs = [(k, x) for k, x in enumerate(logits) if levels[k] <= 0.97]
    step = sum(k * x for k, x in pairs) / sum(k * k for k, _ in pairs)
    return step


def level_of(score, step):
    x = math.log(score / (1 - score)) if score < 1 else 6.0
    return max(0, int(round(x / step)))


def fit_recall(sizes_found):
    """MLE of p_max * logistic(ln(s / s50) / w) on (s, found) pairs."""

    def nll(params):
        p_max = logistic(params[0])
        s50, w = math.exp(params[1]), math.exp(params[2])
        total = 0.0
        for s, found in sizes_found:
            p = min(max(p_max * logistic(math.log(max(s, 1.0) / s50) / w), 1e-9), 1 - 1e-9)
            total -= math.log(p) if found else math.log(1 - p)
        return total

    x, _ = nelder_mead(nll, [1.0, math.log(80.0), math.log(0.3)], [0.5, 0.2, 0.3])
    return logistic(x[0]), math.exp(x[1]), math.exp(x[2])


def fit_loose(sizes_loose):
    """MLE of the loose share a + b * log2(s / 64) (clamped) on found boxes' (s, loose) pairs."""

    def nll(params):
        a, b = params
        total = 0.0
        for s, loose in sizes_loose:
            p = min(max(a + b * math.log2(max(s, 1.0) / 64.0), 1e-3), 1 - 1e-3)
            total -= math.log(p) if loose else math.log(1 - p)
        return total

    x, _ = nelder_mead(nll, [0.15, 0.0], [0.05, 0.05])
    return x[0], x[1]


def fit_scores(sizes_levels, step):
    """MLE of the truncated, rounded normal logit model on (s, level) pairs."""

    def nll(params):
        a, b, sd = params[0], params[1], math.exp(params[2])
        total = 0.0
        for s, k in sizes_levels:
            mu = a + b * math.log2(max(s, 1.0) / 64.0)
            lo = ((k - 0.5) * step - mu) / sd
            hi = ((k + 0.5) * step - mu) / sd
            floor = (-0.5 * step - mu) / sd
            p = (norm_cdf(hi) - norm_cdf(lo)) / max(1 - norm_cdf(floor), 1e-12)
            total -= math.log(max(p, 1e-12))
        return total

    x, _ = nelder_mead(nll, [1.0, 0.5, math.log(1.0)], [0.3, 0.3, 0.3])
    return x[0], x[1], math.exp(x[2])


def atomic_write(path, text):
    directory = os.path.dirname(path) or "."
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".fit-")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def default_csv(root):
    """`shared/data/detector-calibration/...` beside the checkout or beside a folder above it."""
    relative = os.path.join("shared", "data", "detector-calibration", "ssd_mobilenet_v2_real_elephants.csv")
    directory = os.path.dirname(root)
    while True:
        candidate = os.path.join(directory, relative)
        if os.path.isfile(candidate) or os.path.dirname(directory) == directory:
            return candidate
        directory = os.path.dirname(directory)


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--csv", default=default_csv(root))
    parser.add_argument("--out-dir", default=os.path.join(root, "plugins", "ehc_detector", "calibration"))
    args = parser.parse_args()
    if not os.path.isfile(args.csv):
        sys.exit(f"{args.csv}: not found (the calibration table lives in ../shared/data/detector-calibration/)")
    rows = read_rows(args.csv)
    step = fit_score_step([r[4] for r in rows if r[4] is not None])
    max_level = 15

    fits = {}
    for view in VIEWS:
        mine = [r for r in rows if r[0] == view]
        measured_large = [r for r in mine if r[1] >= 24]
        if not measured_large:
            fits[view] = None
            continue
        p_max, s50, w = fit_recall([(r[1], r[2]) for r in mine])
        found = [r for r in mine if r[2]]
        loose_a, loose_b = fit_loose([(r[1], not r[3]) for r in found])
        a, b, sd = fit_scores([(r[1], level_of(r[4], step)) for r in mine if r[4] is not None], step)
        fits[view] = dict(
            p_max=p_max,
            size_50_px=s50,
            size_log_width=w,
            loose_share_at_64px=loose_a,
            loose_share_per_doubling=loose_b,
            score_logit_at_64px=a,
            score_logit_per_doubling=b,
            score_logit_std=sd,
            boxes=len(mine),
            found=len(found),
        )

    # Bins: view, size range, boxes, found at IoU 0.3, found at 0.5, score level counts 0..max.
    bins = {}
    for view, s, d03, d05, score in rows:
        lo = math.floor(s / BIN_PX) * BIN_PX
        b = bins.setdefault((view, lo), [0, 0, 0, [0] * (max_level + 1)])
        b[0] += 1
        b[1] += d03
        b[2] += d05
        if score is not None:
            b[3][min(level_of(score, step), max_level)] += 1
    lines = [
        "# Measured: shipped SSD, six tiles, confidence 0.5, on real elephants (stretch/native/letterbox).",
        "# Made by scripts/fit_simulated_detector.py from ../shared/data/detector-calibration/.",
        "view,net_px_lo,net_px_hi,boxes,found_iou03,found_iou05,score_levels_0_to_%d" % max_level,
    ]
    for (view, lo) in sorted(bins, key=lambda k: (VIEWS.index(k[0]), k[1])):
        n, f3, f5, levels = bins[(view, lo)]
        lines.append(f"{view},{lo:g},{lo + BIN_PX:g},{n},{f3},{f5},{' '.join(map(str, levels))}")
    atomic_write(os.path.join(args.out_dir, "ssd_mobilenet_v2_coco_quant_bins.csv"), "\n".join(lines) + "\n")

    out = [
        "# [detector.simulated] per-view parameters fitted by scripts/fit_simulated_detector.py",
        f"# to {len(rows)} measured boxes (six-tile pass; stretch, native and letterbox variants;",
        f"# boxes under {MAX_NET_PX:g} network px).",
        f"score_logit_step = {step:.4f}",
    ]
    for view in VIEWS:
        fit = fits[view] or fits["oblique_aerial"]
        source = "fitted" if fits[view] else "no box above 24 px measured: the oblique_aerial fit"
        out.append("")
        out.append(f"[{view}]  # {source}")
        for key in [
            "p_max",
            "size_50_px",
            "size_log_width",
            "loose_share_at_64px",
            "loose_share_per_doubling",
            "score_logit_at_64px",
            "score_logit_per_doubling",
            "score_logit_std",
        ]:
            out.append(f"{key} = {fit[key]:.4f}")
    atomic_write(os.path.join(args.out_dir, "ssd_mobilenet_v2_coco_quant.toml"), "\n".join(out) + "\n")

    for view in VIEWS:
        f = fits[view]
        if f:
            print(
                f"{view}: {f['boxes']} boxes, found {f['found']}; p_max {f['p_max']:.3f} "
                f"s50 {f['size_50_px']:.1f} w {f['size_log_width']:.3f} "
                f"loose {f['loose_share_at_64px']:.3f} + {f['loose_share_per_doubling']:.3f}*log2(s/64) "
                f"score logit {f['score_logit_at_64px']:.3f} + {f['score_logit_per_doubling']:.3f}*log2(s/64) "
                f"sd {f['score_logit_std']:.3f}"
            )
        else:
            print(f"{view}: no box above 24 px; takes the oblique_aerial fit")
    print(f"score logit step {step:.4f}; wrote {args.out_dir}")


if __name__ == "__main__":
    main()
