#!/usr/bin/env bash
# A short GPU run after a change to the matcher (see bench/gpu_session.sh for the full one),
# the figures first (what a run cut short leaves under $OUT still comes back): the aggregation
# kernels alone at 4K (python -m bench.aggregation); the 4K matcher with 8 paths, its fields
# left on the device, downloaded into reused page-locked NumPy arrays and into new ones (and
# with a faster aggregation where the kernels show one); then the CUDA-parametrised tests of
# the matcher, the staging and the NumPy API. Logs and JSON under $OUT.
set -uo pipefail
OUT=${OUT:-/tmp/vsynth-gpu}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
[ -e vsynth/kernels ] || ln -s ../kernels vsynth/kernels
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/card.txt"
for paths in 8; do
  timeout 60 python3 -m bench.aggregation --device cuda --size 3840x2160 --planes 16 --directions $paths \
    --json "$OUT/aggregation-cuda-$paths.json" > "$OUT/aggregation-cuda-$paths.log" 2>&1
  echo "aggregation, $paths paths: exit $?"; grep -v "^Module" "$OUT/aggregation-cuda-$paths.log" | tail -5
done
runs=("device" "reused" "numpy")
# the matcher with another aggregation only where the kernels alone say it is faster than the default
more=$(python3 -c "import json, sys; v = {k: r for k, r in json.load(open(sys.argv[1]))['variants'].items() if r['equal']}
base = v['packed-prefetch']['seconds']
if min(v['separate']['seconds'], v['separate-prefetch']['seconds']) < base: print('separate')
groups = [(v[k]['seconds'], k[6:]) for k in v if k.startswith('group-')]
if groups and min(groups)[0] < base: print('group-' + min(groups)[1])" "$OUT/aggregation-cuda-8.json" 2>/dev/null)
for m in $more; do
  case $m in separate) runs+=("device --separate");; group-*) runs+=("device --group ${m#group-}" "reused --group ${m#group-}");; esac
done
for run in "${runs[@]}"; do
  name=$(echo "$run" | sed 's/ --/-/; s/ /-/g')
  timeout 75 python3 -m bench.matching --device cuda --pair planes --size 3840x2160 --repeats 5 --directions 8 \
    --output $run --json "$OUT/matching-cuda-8-$name.json" > "$OUT/matching-cuda-8-$name.log" 2>&1
  echo "matching 8 paths, $run: exit $?"; grep -v "^Module" "$OUT/matching-cuda-8-$name.log" | tail -5
done
timeout 120 python3 -m pytest -q -p no:cacheprovider -rfs -k cuda tests/test_staging.py tests/test_matching.py \
  tests/test_dense.py > "$OUT/tests-cuda.log" 2>&1
echo "tests: exit $?"; tail -3 "$OUT/tests-cuda.log"
