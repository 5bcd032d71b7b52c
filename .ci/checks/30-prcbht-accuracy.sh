#!/usr/bin/env bash
# pRCBHT accuracy on the authors' logs (issue 12): the evaluation of docs/accuracy.md
# ("## pRCBHT (issue 12)") with the balanced accuracy it achieved as a regression floor.
# Sim-trained models (first 7 SIM_HIRO_ONE_SA_SUCCESS successes with four state times + 24
# failures by hash for the cv profile), tested on the rest of hiro_sim and on all real_hiro.
set -euo pipefail
DATA="${SNAPSENSE_SHARED:-../shared}/data"
if [ ! -d "$DATA" ]; then
    echo "prcbht accuracy: $DATA not present, skipped"
    exit 0
fi
OUT="$(mktemp -d)"
trap 'rm -rf "$OUT"' EXIT
for TEST in hiro_sim real_hiro; do
    python -m rcbht evaluate --train "$DATA/hiro_sim" --train-source SIM_HIRO_ONE_SA_SUCCESS \
        --train-failures 24 --test "$DATA/$TEST" --out "$OUT/$TEST" > "$OUT/$TEST.log"
done
python - "$OUT" <<'PY'
import json, sys
# Balanced accuracy achieved (hiro_sim 0.598/0.683/0.744/0.866, real_hiro 0.574/0.478/0.676/0.676),
# less 0.02: paper-2012's thresholds are ~0.002, so a last-bit change in the vectorised filter
# flips single trials (it moved real_hiro paper-2012 from 0.487 to 0.478); a real regression
# moves several.
FLOORS = {
    "hiro_sim": {"pRCBHT rcbht-2016": 0.57, "pRCBHT paper-2012": 0.66,
                 "pRCBHT shipped-2012": 0.72, "pRCBHT cv": 0.84},
    "real_hiro": {"pRCBHT rcbht-2016": 0.55, "pRCBHT paper-2012": 0.45,
                  "pRCBHT shipped-2012": 0.65, "pRCBHT cv": 0.65},
}
THRESHOLDS_SHIPPED = {"Rotation": 0.27, "Snap": 0.51, "Mating": 0.74}  # paper, +- 0.05
bad = []
for split, floors in FLOORS.items():
    rep = json.load(open(f"{sys.argv[1]}/{split}/report.json"))
    for method, floor in floors.items():
        ba = rep["methods"][method]["overall"]["balanced_accuracy"]
        print(f"{split:9s} {method:22s} balanced accuracy {ba:.3f} (floor {floor})")
        if ba is None or ba < floor:
            bad.append(f"{split} {method}: {ba} < {floor}")
    th = rep["models"]["shipped-2012"]["thresholds"]
    for s, v in THRESHOLDS_SHIPPED.items():
        if abs(th[s] - v) > 0.05:
            bad.append(f"{split} shipped-2012 threshold {s} {th[s]:.3f} not within 0.05 of {v}")
if bad:
    print("CI FAILURE: pRCBHT accuracy regressed:\n  " + "\n  ".join(bad), file=sys.stderr)
    sys.exit(1)
print("prcbht accuracy: OK")
PY
