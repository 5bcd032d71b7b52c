#!/usr/bin/env bash
# The README's main command, run from outside the checkout so that the installed package (and
# its package data: URDFs, bundled models) is what runs: one nominal trial must succeed.
set -euo pipefail
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
cd "$WORK"
snapsense run --out "$WORK/run" --json > "$WORK/summary.json"
python - "$WORK/summary.json" "$WORK/run" <<'PY'
import json, pathlib, sys
summary = json.loads(pathlib.Path(sys.argv[1]).read_text())
trial = json.loads((pathlib.Path(sys.argv[2]) / "trial.json").read_text())
for name in ("R_Torques.dat", "R_State.dat", "trial.json"):
    assert (pathlib.Path(sys.argv[2]) / name).is_file(), f"snapsense run wrote no {name}"
if trial["outcome"] != "success":
    sys.exit(f"CI FAILURE: nominal snapsense run gave {trial['outcome']} ({trial.get('failed_state')})")
print("snapsense run (installed): nominal outcome", trial["outcome"])
PY
