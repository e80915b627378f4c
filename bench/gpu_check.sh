#!/usr/bin/env bash
# A short GPU run after a change to the matcher (see bench/gpu_session.sh for the full one):
# the sweep's CUDA-parametrised tests and the 4K matcher with 8 and 4 paths; logs under $OUT.
set -uo pipefail
OUT=${OUT:-/tmp/vsynth-gpu}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
[ -e vsynth/kernels ] || ln -s ../kernels vsynth/kernels
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/card.txt"
timeout 90 python3 -m pytest -q -p no:cacheprovider -rfs -k cuda tests/test_matching.py > "$OUT/tests-cuda.log" 2>&1
echo "tests: exit $?"; tail -3 "$OUT/tests-cuda.log"
for d in 8 4; do
  timeout 80 python3 -m bench.matching --device cuda --pair planes --size 3840x2160 --repeats 5 --directions $d \
    --json "$OUT/matching-cuda-$d.json" > "$OUT/matching-cuda-$d.log" 2>&1
  echo "matching $d paths: exit $?"; grep -v "^Module" "$OUT/matching-cuda-$d.log" | tail -5
done
