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
# Balanced accuracy achieved when this check was written (rounded down), per test split.
FLOORS = {
    "hiro_sim": {"pRCBHT rcbht-2016": 0.59, "pRCBHT paper-2012": 0.68,
                 "pRCBHT shipped-2012": 0.74, "pRCBHT cv": 0.86},
    "real_hiro": {"pRCBHT rcbht-2016": 0.57, "pRCBHT paper-2012": 0.48,
                  "pRCBHT shipped-2012": 0.67, "pRCBHT cv": 0.67},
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
