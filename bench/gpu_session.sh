#!/usr/bin/env bash
# One GPU session, run from the repository root on the device machine once warp imports
# (see README, "GPU"): the CUDA tests, the kernel benchmark, the render loop and the API
# benchmark, logs and JSON under $OUT. Each step has its own time limit (seconds, settable).
set -uo pipefail
OUT=${OUT:-/tmp/vsynth-gpu}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
# A checkout without `pip install -e .`: kernels/ is vsynth.kernels once installed; link it.
[ -e vsynth/kernels ] || ln -s ../kernels vsynth/kernels
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory,clocks.max.sm,power.limit --format=csv | tee "$OUT/card.txt"
python3 -c "import warp, torch; print('warp', warp.config.version, 'torch', torch.__version__)" | tee -a "$OUT/card.txt"
timeout "${TESTS_S:-150}" python3 -m pytest -q -p no:cacheprovider -rs -x \
  tests/test_dense.py tests/test_render.py tests/test_correction.py ${EXTRA_TESTS:-} 2>&1 | tee "$OUT/tests-cuda.log"
timeout "${RENDER_S:-60}" python3 -m bench.render_loop --device cuda --sweeps 7 2>&1 | tee "$OUT/render-loop-cuda.log"
timeout "${BENCH_S:-200}" python3 -m bench --device cuda --sizes ${SIZES:-1e5 1e6 16e6 64e6} \
  --ks ${KS:-1 9 32} --budget 0.5 --out "$OUT/results-cuda.json" 2>&1 | tee "$OUT/bench-cuda.log"
timeout "${API_S:-120}" python3 -m bench.api --device cuda --sizes ${API_SIZES:-1e6 16e6} --ks 1 9 \
  --budget 1 --out "$OUT/api-cuda.json" 2>&1 | tee "$OUT/api-cuda.log"
