#!/usr/bin/env bash
# A short GPU run after a change to the matcher or the host-device copies (see
# bench/gpu_session.sh for the full one): the CUDA-parametrised tests of the matcher, the
# staging and the NumPy API; the 4K matcher with 8 paths and the NumPy API at 16e6 points,
# each with the pinned staging (vsynth.staging, --copies pinned) and with the plain copies;
# logs and JSON under $OUT.
set -uo pipefail
OUT=${OUT:-/tmp/vsynth-gpu}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
[ -e vsynth/kernels ] || ln -s ../kernels vsynth/kernels
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/card.txt"
timeout 100 python3 -m pytest -q -p no:cacheprovider -rfs -k cuda tests/test_staging.py tests/test_matching.py \
  tests/test_dense.py > "$OUT/tests-cuda.log" 2>&1
echo "tests: exit $?"; tail -3 "$OUT/tests-cuda.log"
for mode in pinned pageable; do
  flag="--copies $mode"
  timeout 60 python3 -m bench.matching --device cuda --pair planes --size 3840x2160 --repeats 5 --directions 8 $flag \
    --json "$OUT/matching-cuda-8-$mode.json" > "$OUT/matching-cuda-8-$mode.log" 2>&1
  echo "matching 8 paths, $mode: exit $?"; grep -v "^Module" "$OUT/matching-cuda-8-$mode.log" | tail -4
  timeout 70 python3 -m bench.api --device cuda --sizes 16e6 --ks 1 --budget 0.5 $flag \
    --out "$OUT/api-cuda-$mode.json" > "$OUT/api-cuda-$mode.log" 2>&1
  echo "api, $mode: exit $?"; grep -v "^Module" "$OUT/api-cuda-$mode.log" | tail -12
done
