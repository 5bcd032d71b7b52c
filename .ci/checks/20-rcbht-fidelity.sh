#!/usr/bin/env bash
# RCBHT fidelity against both oracles of ../shared/data (rcbht_octave, rcbht_original):
# prints the agreement per layer and fails below the rcbht_octave targets of issue 5.
set -euo pipefail
DATA="${SNAPSENSE_SHARED:-../shared}/data"
if [ ! -d "$DATA" ]; then
    echo "rcbht fidelity: $DATA not present, skipped"
    exit 0
fi
python -m rcbht.fidelity "$DATA"
