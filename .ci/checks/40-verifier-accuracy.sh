#!/usr/bin/env bash
# SnapVerifier (issue 13): the leak-controlled protocol of docs/accuracy.md
# ("## SnapVerifier (issue 13)"), grouped nested CV inside each shared split, with the balanced
# accuracy it achieved (leak control "without state-file features") as a regression floor.
# CI runs the two cheapest leak controls (no state-file features; recording cut at the end of
# the capped Mating window, taxonomy re-run); docs/accuracy.md has all of them.
set -euo pipefail
SHARED="${SNAPSENSE_SHARED:-../shared}"
if [ ! -d "$SHARED/data" ]; then
    echo "verifier accuracy: $SHARED/data not present, skipped"
    exit 0
fi
OUT="$(mktemp -d)"
trap 'rm -rf "$OUT"' EXIT
# Floors (split 0 = hiro_sim, 1 = real_hiro): achieved 0.984 and 0.898 when this check was
# written (docs/accuracy.md), minus a small margin.
python -m rcbht evaluate --protocol --shared "$SHARED" --variants no_state_features mating_cut \
    --out "$OUT" --floor 0 0.97 --floor 1 0.85 > "$OUT/log.txt" || {
    tail -n 40 "$OUT/log.txt"
    echo "CI FAILURE: SnapVerifier balanced accuracy below its floor" >&2
    exit 1
}
grep -E "^floor " "$OUT/log.txt"
echo "verifier accuracy: OK"
