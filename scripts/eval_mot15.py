#!/usr/bin/env python3
"""MOT15 evaluation helpers for ehc_association (run through scripts/eval_mot15.sh).

Subcommands:
  evaluate --mot-dir D --results R [--results R2 ...] [--json OUT]
      Evaluate result folders (each holding <seq>.txt per sequence of D) with TrackEval 1.3.0
      (MOT15 benchmark, no preprocessing) and print HOTA, MOTA, IDF1, IDSW, FP, FN per sequence
      and combined.
  sort --mot-dir D --out R
      A SORT-like baseline, written here from the SORT paper (Bewley et al. 2016, "Simple Online
      and Realtime Tracking"): Kalman filter on [cx, cy, area, aspect] with constant velocity on
      the first three, IoU-only Hungarian matching at IoU >= 0.3, max_age = 1, min_hits = 3.
      Noise values are those SORT's published defaults use (R = diag(1, 1, 10, 10); initial
      velocity variance 1e4, position 10; Q = diag(1, 1, 1, 1, 0.01, 0.01, 1e-4)).
  gt --mot-dir D --out R
      Ground truth (rows with conf != 0) written as tracker output: must score 100.
"""
import argparse
import configparser
import contextlib
import io
import json
import os
import sys
import tempfile

import numpy as np


def sequences(mot_dir):
    return sorted(d for d in os.listdir(mot_dir) if os.path.isfile(os.path.join(mot_dir, d, "seqinfo.ini")))


def seq_length(mot_dir, seq):
    ini = configparser.ConfigParser()
    ini.read(os.path.join(mot_dir, seq, "seqinfo.ini"))
    return int(ini["Sequence"]["seqLength"])


# ---------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------
def build_layout(tmp, mot_dir, results):
    """TrackEval's MOTChallenge layout: gt/MOT15-train/<seq>/{gt/gt.txt,seqinfo.ini},
    gt/seqmaps/MOT15-train.txt, trackers/MOT15-train/<tracker>/data/<seq>.txt."""
    seqs = sequences(mot_dir)
    gt_root = os.path.join(tmp, "gt")
    for seq in seqs:
        d = os.path.join(gt_root, "MOT15-train", seq)
        os.makedirs(os.path.join(d, "gt"))
        os.symlink(os.path.abspath(os.path.join(mot_dir, seq, "gt", "gt.txt")), os.path.join(d, "gt", "gt.txt"))
        os.symlink(os.path.abspath(os.path.join(mot_dir, seq, "seqinfo.ini")), os.path.join(d, "seqinfo.ini"))
    os.makedirs(os.path.join(gt_root, "seqmaps"))
    with open(os.path.join(gt_root, "seqmaps", "MOT15-train.txt"), "w") as f:
        f.write("name\n" + "".join(s + "\n" for s in seqs))
    names = []
    for i, res in enumerate(results):
        name = f"{i}_{os.path.basename(os.path.normpath(res))}"
        data = os.path.join(tmp, "trackers", "MOT15-train", name, "data")
        os.makedirs(data)
        for seq in seqs:
            src = os.path.join(res, seq + ".txt")
            if not os.path.isfile(src):
                sys.exit(f"eval_mot15: missing result file {src}")
            os.symlink(os.path.abspath(src), os.path.join(data, seq + ".txt"))
        names.append(name)
    return gt_root, os.path.join(tmp, "trackers"), names, seqs


def evaluate(mot_dir, results):
    import trackeval

    with tempfile.TemporaryDirectory(prefix="ehc-mot15-") as tmp:
        gt_root, trackers_root, names, seqs = build_layout(tmp, mot_dir, results)
        eval_config = trackeval.Evaluator.get_default_eval_config()
        eval_config.update({
            "USE_PARALLEL": False, "PRINT_RESULTS": False, "PRINT_ONLY_COMBINED": False,
            "PRINT_CONFIG": False, "TIME_PROGRESS": False, "DISPLAY_LESS_PROGRESS": True,
            "OUTPUT_SUMMARY": False, "OUTPUT_EMPTY_CLASSES": False, "OUTPUT_DETAILED": False,
            "PLOT_CURVES": False,
        })
        dataset_config = trackeval.datasets.MotChallenge2DBox.get_default_dataset_config()
        dataset_config.update({
            "GT_FOLDER": gt_root, "TRACKERS_FOLDER": trackers_root, "OUTPUT_FOLDER": os.path.join(tmp, "out"),
            "TRACKERS_TO_EVAL": names, "BENCHMARK": "MOT15", "SPLIT_TO_EVAL": "train",
            "DO_PREPROC": False, "PRINT_CONFIG": False,
        })
        # TrackEval prints its configuration and progress; keep only our table.
        with contextlib.redirect_stdout(io.StringIO()):
            evaluator = trackeval.Evaluator(eval_config)
            dataset = trackeval.datasets.MotChallenge2DBox(dataset_config)
            metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR(), trackeval.metrics.Identity()]
            output, _ = evaluator.evaluate([dataset], metrics)
    table = {}
    for name, res in zip(results, names):
        per = output["MotChallenge2DBox"][res]
        rows = {}
        for seq in seqs + ["COMBINED_SEQ"]:
            m = per[seq]["pedestrian"]
            rows[seq] = {
                "HOTA": 100 * float(np.mean(m["HOTA"]["HOTA"])),
                "MOTA": 100 * float(m["CLEAR"]["MOTA"]),
                "MOTP": 100 * float(m["CLEAR"]["MOTP"]),
                "IDF1": 100 * float(m["Identity"]["IDF1"]),
                "IDSW": int(m["CLEAR"]["IDSW"]),
                "FP": int(m["CLEAR"]["CLR_FP"]),
                "FN": int(m["CLEAR"]["CLR_FN"]),
                "MT": int(m["CLEAR"]["MT"]),
                "ML": int(m["CLEAR"]["ML"]),
                "Frag": int(m["CLEAR"]["Frag"]),
            }
        table[name] = rows
    return table


def print_table(name, rows):
    print(f"\n{name}")
    cols = ["HOTA", "MOTA", "IDF1", "IDSW", "FP", "FN", "MOTP", "MT", "ML", "Frag"]
    print(f"{'sequence':<16}" + "".join(f"{c:>8}" for c in cols))
    for seq, r in rows.items():
        label = "COMBINED" if seq == "COMBINED_SEQ" else seq
        cells = "".join(f"{r[c]:>8.2f}" if isinstance(r[c], float) else f"{r[c]:>8d}" for c in cols)
        print(f"{label:<16}{cells}")


# ---------------------------------------------------------------------------------------------
# SORT-like baseline (our own code, from the paper's description)
# ---------------------------------------------------------------------------------------------
class SortTrack:
    def __init__(self, box, track_id):
        # x = [cx, cy, s, r, vcx, vcy, vs]; s = area, r = aspect ratio w/h.
        self.x = np.zeros(7)
        self.x[:4] = to_z(box)
        self.P = np.diag([10.0, 10.0, 10.0, 10.0, 1e4, 1e4, 1e4])
        self.id = track_id
        self.time_since_update = 0
        self.hit_streak = 0

    F = np.eye(7)
    F[0, 4] = F[1, 5] = F[2, 6] = 1.0
    H = np.eye(4, 7)
    Q = np.diag([1.0, 1.0, 1.0, 1.0, 0.01, 0.01, 1e-4])
    R = np.diag([1.0, 1.0, 10.0, 10.0])

    def predict(self):
        if self.x[2] + self.x[6] <= 0:
            self.x[6] = 0.0
        self.x = self.F @ self.x
        self.P = self.F @ self.P @ self.F.T + self.Q
        if self.time_since_update > 0:
            self.hit_streak = 0
        self.time_since_update += 1
        return to_box(self.x)

    def update(self, box):
        y = to_z(box) - self.H @ self.x
        S = self.H @ self.P @ self.H.T + self.R
        K = self.P @ self.H.T @ np.linalg.inv(S)
        self.x = self.x + K @ y
        self.P = (np.eye(7) - K @ self.H) @ self.P
        self.time_since_update = 0
        self.hit_streak += 1


def to_z(b):
    w, h = b[2] - b[0], b[3] - b[1]
    return np.array([b[0] + w / 2, b[1] + h / 2, w * h, w / float(h)])


def to_box(x):
    w = np.sqrt(max(x[2] * x[3], 0.0))
    h = x[2] / w if w > 0 else 0.0
    return np.array([x[0] - w / 2, x[1] - h / 2, x[0] + w / 2, x[1] + h / 2])


def iou_matrix(a, b):
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    a, b = np.asarray(a)[:, None, :], np.asarray(b)[None, :, :]
    w = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    h = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = w * h
    area = lambda x: (x[..., 2] - x[..., 0]) * (x[..., 3] - x[..., 1])
    return inter / (area(a) + area(b) - inter)


def sort_sequence(dets_by_frame, n_frames, max_age=1, min_hits=3, iou_threshold=0.3):
    from scipy.optimize import linear_sum_assignment

    tracks, out, next_id = [], [], 1
    for frame in range(1, n_frames + 1):
        dets = dets_by_frame.get(frame, np.zeros((0, 4)))
        predicted = [t.predict() for t in tracks]
        keep = [i for i, p in enumerate(predicted) if np.all(np.isfinite(p))]
        tracks, predicted = [tracks[i] for i in keep], [predicted[i] for i in keep]
        iou = iou_matrix(dets, predicted)
        matched_d, matched_t = set(), set()
        if iou.size:
            rows, cols = linear_sum_assignment(-iou)
            for d, t in zip(rows, cols):
                if iou[d, t] >= iou_threshold:
                    tracks[t].update(dets[d])
                    matched_d.add(d)
                    matched_t.add(t)
        for d in range(len(dets)):
            if d not in matched_d:
                tracks.append(SortTrack(dets[d], next_id))
                next_id += 1
        alive = []
        for t in tracks:
            if t.time_since_update < 1 and (t.hit_streak >= min_hits or frame <= min_hits):
                b = to_box(t.x)
                out.append((frame, t.id, b[0], b[1], b[2] - b[0], b[3] - b[1]))
            if t.time_since_update <= max_age:
                alive.append(t)
        tracks = alive
    return out


def run_sort(mot_dir, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    for seq in sequences(mot_dir):
        raw = np.loadtxt(os.path.join(mot_dir, seq, "det", "det.txt"), delimiter=",", ndmin=2)
        by_frame = {}
        for r in raw:
            by_frame.setdefault(int(r[0]), []).append([r[2], r[3], r[2] + r[4], r[3] + r[5]])
        by_frame = {k: np.array(v) for k, v in by_frame.items()}
        rows = sort_sequence(by_frame, seq_length(mot_dir, seq))
        with open(os.path.join(out_dir, seq + ".txt"), "w") as f:
            for fr, i, x, y, w, h in rows:
                f.write(f"{fr},{i},{x:.2f},{y:.2f},{w:.2f},{h:.2f},1,-1,-1,-1\n")


def run_gt(mot_dir, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    for seq in sequences(mot_dir):
        with open(os.path.join(mot_dir, seq, "gt", "gt.txt")) as f, open(os.path.join(out_dir, seq + ".txt"), "w") as g:
            for line in f:
                p = line.strip().split(",")
                if len(p) >= 7 and float(p[6]) != 0:
                    g.write(",".join(p[:6] + ["1", "-1", "-1", "-1"]) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("evaluate")
    e.add_argument("--mot-dir", required=True)
    e.add_argument("--results", required=True, action="append")
    e.add_argument("--json")
    e.add_argument("--quiet", action="store_true", help="only the combined row")
    for name in ("sort", "gt"):
        s = sub.add_parser(name)
        s.add_argument("--mot-dir", required=True)
        s.add_argument("--out", required=True)
    args = ap.parse_args()
    if args.cmd == "evaluate":
        table = evaluate(args.mot_dir, args.results)
        for name, rows in table.items():
            print_table(name, {"COMBINED_SEQ": rows["COMBINED_SEQ"]} if args.quiet else rows)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(table, f, indent=1)
    elif args.cmd == "sort":
        run_sort(args.mot_dir, args.out)
    else:
        run_gt(args.mot_dir, args.out)


if __name__ == "__main__":
    main()
