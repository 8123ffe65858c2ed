#!/usr/bin/env bash
# Track the six MOT15 train sequences with ehc_association and score them with TrackEval 1.3.0.
#
# usage: scripts/eval_mot15.sh [--sort] [--set key=value ...]
#   --sort         also run and score the SORT-like baseline (scripts/eval_mot15.py sort); with
#                  SORT's defaults it reproduces the figures in tests/data/mot15/README.md.
#   --set k=v      override one [association] key for this run (TOML value), e.g. max_age_frames=5.
# environment:
#   EHC_MOT15_DIR     data (default: tests/data/mot15, the six sequences shipped for the tests)
#   CARGO_TARGET_DIR  cargo's target folder (default: target/)
#   EHC_EVAL_OUT      where result files go (default: out/mot15/)
# Prints HOTA, MOTA, IDF1, ID switches, FP, FN (and MOTP, MT, ML, Frag) per sequence and combined.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
MOT_DIR=${EHC_MOT15_DIR:-$ROOT/tests/data/mot15}
OUT=${EHC_EVAL_OUT:-$ROOT/out/mot15}
VENV=$ROOT/.venv

with_sort=0
overrides=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --sort) with_sort=1; shift ;;
    --set) [[ $# -ge 2 ]] || { echo "eval_mot15: --set needs key=value" >&2; exit 2; }
           overrides+=(--set "$2"); shift 2 ;;
    *) echo "eval_mot15: unknown argument $1" >&2; exit 2 ;;
  esac
done

[[ -d $MOT_DIR ]] || { echo "eval_mot15: no MOT15 data at $MOT_DIR (set EHC_MOT15_DIR)" >&2; exit 1; }

# TrackEval 1.3.0 imports numpy (>= 2.3 on Python >= 3.11), scipy, and, through its package
# dependencies, opencv-python, pycocotools, matplotlib, pillow and tabulate; pip brings them all.
if ! "$VENV/bin/python" -c 'import trackeval' 2>/dev/null; then
  echo "eval_mot15: setting up $VENV with trackeval 1.3.0" >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check 'trackeval==1.3.0'
fi

cd "$ROOT"
cargo build --release --quiet -p ehc_association --example track_mot
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
rm -rf "$OUT/ehc"
"$TARGET/release/examples/track_mot" --mot-dir "$MOT_DIR" --out-dir "$OUT/ehc" "${overrides[@]}"

results=(--results "$OUT/ehc")
if [[ $with_sort -eq 1 ]]; then
  "$VENV/bin/python" "$ROOT/scripts/eval_mot15.py" sort --mot-dir "$MOT_DIR" --out "$OUT/sort"
  results+=(--results "$OUT/sort")
fi
"$VENV/bin/python" "$ROOT/scripts/eval_mot15.py" evaluate --mot-dir "$MOT_DIR" "${results[@]}" --json "$OUT/metrics.json"
echo
echo "SORT (README, defaults): COMBINED HOTA 34.57  MOTA 33.97  IDF1 43.47  IDSW 274  FP 3311  FN 11660"
