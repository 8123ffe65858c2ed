#!/usr/bin/env bash
# Do ehc_association's defaults hold on sequences they were not tuned on? Leave-one-sequence-out
# on the six MOT15 train sequences: for each sequence, the [association] setting with the best
# mean HOTA on the *other five* (from a small grid around the defaults) tracks it; the six
# held-out result files are then scored together by TrackEval, as one unseen set.
#
# usage: scripts/eval_mot15_loo.sh        (environment as scripts/eval_mot15.sh; ~2 min)
# Grid: min_birth_score {0.8, 0.9} x max_age_frames {6, 12, 20} x
#       acceleration_std_per_extent {3.0, 4.5, 6.0}.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
MOT_DIR=${EHC_MOT15_DIR:-$ROOT/tests/data/mot15}
OUT=${EHC_EVAL_OUT:-$ROOT/out/mot15-loo}
mkdir -p "$OUT"

for b in 0.8 0.9; do for a in 6 12 20; do for acc in 3.0 4.5 6.0; do
  name=birth${b}_age${a}_acc${acc}
  echo "eval_mot15_loo: $name" >&2
  EHC_EVAL_OUT="$OUT/$name" "$ROOT/scripts/eval_mot15.sh" --set min_birth_score=$b \
    --set max_age_frames=$a --set acceleration_std_per_extent=$acc > "$OUT/$name.txt"
done; done; done

rm -rf "$OUT/held-out" && mkdir -p "$OUT/held-out"
"$ROOT/.venv/bin/python" - "$OUT" <<'PY'
import glob, os, shutil, sys
out = sys.argv[1]
seqs = ["ADL-Rundle-8", "ETH-Pedcross2", "ETH-Sunnyday", "KITTI-17", "TUD-Campus", "Venice-2"]
hota = {}
for f in glob.glob(f"{out}/*.txt"):
    rows = {p[0]: float(p[1]) for p in (l.split() for l in open(f)) if p and p[0] in seqs}
    if len(rows) == 6:
        hota[os.path.basename(f)[:-4]] = rows
for s in seqs:
    best = max(sorted(hota), key=lambda c: sum(v for k, v in hota[c].items() if k != s))
    print(f"{s:15s} tracked with {best} (best mean HOTA on the other five)")
    shutil.copy(f"{out}/{best}/ehc/{s}.txt", f"{out}/held-out/{s}.txt")
PY
"$ROOT/.venv/bin/python" "$ROOT/scripts/eval_mot15.py" evaluate --mot-dir "$MOT_DIR" --results "$OUT/held-out"
echo
echo "SORT (README, defaults): COMBINED HOTA 34.57  MOTA 33.97  IDF1 43.47  IDSW 274  FP 3311  FN 11660"
