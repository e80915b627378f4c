#!/usr/bin/env bash
# One GPU session, run from the repository root on the device machine once warp imports
# (see README, "GPU"): the CUDA tests, the kernel and API benchmarks, the render loop, the
# image renderer and the dense matcher; logs and JSON under $OUT. Each step has its own
# time limit in seconds (settable), so one slow step cannot take the others' time.
set -uo pipefail
OUT=${OUT:-/tmp/vsynth-gpu}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
# A checkout without `pip install -e .`: kernels/ is vsynth.kernels once installed; link it.
[ -e vsynth/kernels ] || ln -s ../kernels vsynth/kernels
step() {  # step NAME SECONDS COMMAND...: run, log to $OUT/NAME.log, note the exit status
  local name=$1 limit=$2
  shift 2
  local t0=$SECONDS
  timeout "$limit" "$@" > "$OUT/$name.log" 2>&1
  echo "$name: exit $? in $((SECONDS - t0)) s" | tee -a "$OUT/steps.txt"
}
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory,clocks.max.sm,power.limit --format=csv | tee "$OUT/card.txt"
python3 -c "import warp, torch; print('warp', warp.config.version, 'torch', torch.__version__)" | tee -a "$OUT/card.txt"
run_step() {  # the steps by name, in the order $STEPS gives (default: all, in this order)
  case $1 in
  tests) step tests-cuda "${TESTS_S:-120}" python3 -m pytest -q -p no:cacheprovider -rs --maxfail=30 -k cuda \
    tests/test_dense.py tests/test_render.py tests/test_correction.py tests/test_splatting.py \
    tests/test_matching.py tests/test_completion.py tests/test_fields.py tests/test_raycast.py tests/test_staging.py ;;
  render) step render-loop-cuda "${RENDER_S:-45}" python3 -m bench.render_loop --device cuda --sweeps 7 ;;
  bench) step bench-cuda "${BENCH_S:-130}" python3 -m bench --device cuda --sizes ${SIZES:-1e6 16e6} \
    --ks ${KS:-1 9} --budget 0.5 --out "$OUT/results-cuda.json" ;;
  api) step api-cuda "${API_S:-80}" python3 -m bench.api --device cuda --sizes ${API_SIZES:-1e6 16e6} --ks 1 9 \
    --budget 1 --out "$OUT/api-cuda.json" ;;
  images) step images-cuda "${IMAGES_S:-60}" python3 -m bench.render_images --device cuda --sizes 1920x1080 3840x2160 \
    --frames 60 --lens --json "$OUT/images-cuda.json" ;;
  matching) step matching-cuda "${MATCH_S:-90}" python3 -m bench.matching --device cuda --pair planes --size 3840x2160 \
    --repeats 3 --json "$OUT/matching-cuda.json" ;;
  esac
}
for name in ${STEPS:-tests render bench api images matching}; do run_step "$name"; done
cat "$OUT/steps.txt"
