#!/usr/bin/env bash
# A short GPU run after a change to the matcher (see bench/gpu_session.sh for the full one),
# the figures first (what a run cut short leaves under $OUT still comes back): the aggregation
# kernels alone at 4K (python -m bench.aggregation); the 4K matcher with 8 paths, its images
# given as NumPy arrays and as device arrays, its fields left on the device and downloaded
# into new NumPy arrays, its paths summed by int32 atomics (the
# default) and packed, with one thread and with 4 threads on each scanline (one process, one
# rendering of the pair); then the CUDA-parametrised tests of the matcher, the staging and
# the NumPy API. Logs and JSON under $OUT. STEPS (default "aggregation matching tests") picks
# some, so that a machine's time can be spent in several short calls, each returning its
# figures (a call cut off returns nothing).
set -uo pipefail
OUT=${OUT:-/tmp/vsynth-gpu}
STEPS=${STEPS:-aggregation matching tests}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
[ -e vsynth/kernels ] || ln -s ../kernels vsynth/kernels
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/card.txt"
if [[ " $STEPS " == *" aggregation "* ]]; then
  timeout 150 python3 -m bench.aggregation --device cuda --size 3840x2160 --planes 16 --directions 8 \
    --json "$OUT/aggregation-cuda-8.json" > "$OUT/aggregation-cuda-8.log" 2>&1
  echo "aggregation, 8 paths: exit $?"; grep -v "^Module" "$OUT/aggregation-cuda-8.log" | tail -12
fi
if [[ " $STEPS " == *" matching "* ]]; then
  timeout 240 python3 -m bench.matching --device cuda --pair planes --size 3840x2160 --repeats 5 --directions 8 \
    --input numpy device --output device numpy --sums int32 packed --group 1 4 \
    --json "$OUT/matching-cuda-8.json" > "$OUT/matching-cuda-8.log" 2>&1
  echo "matching 8 paths: exit $?"; grep -v "^Module" "$OUT/matching-cuda-8.log" | tail -22
fi
if [[ " $STEPS " == *" tests "* ]]; then
  timeout 150 python3 -m pytest -q -p no:cacheprovider -rfs -k cuda tests/test_staging.py tests/test_matching.py \
    tests/test_dense.py > "$OUT/tests-cuda.log" 2>&1
  echo "tests: exit $?"; tail -3 "$OUT/tests-cuda.log"
fi
