#!/usr/bin/env bash
# Sweeps on Ray (issue 7): install the optional [cluster] extra and run the Ray-marked sweep
# tests, which start a local Ray with ray.init(num_cpus=2).
set -euo pipefail
pip install --quiet '.[cluster]'
python -c "import ray" || { echo "CI FAILURE: the [cluster] extra did not install ray" >&2; exit 1; }
set +e
pytest -m ray tests/pivot/test_sweep.py
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
    echo "CI FAILURE: no Ray sweep test collected" >&2
    exit 1
fi
exit "$rc"
