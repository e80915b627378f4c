# Request 167 (bench/RESULTS.md): the committed vsynth/matching.py (here tmp_old_matching.py, from git show HEAD)
# against a trial with page-locked uploads (the working tree then; not committed), alternated.
set -u
export PYTHONPATH=$PWD/.devwarp/site
[ -e vsynth/kernels ] || ln -s ../kernels vsynth/kernels
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory,clocks.max.sm,power.limit --format=csv > $OUT/card.txt
cp vsynth/matching.py /tmp/new_matching.py
run() { timeout 150 python3 -m bench.matching --device cuda --pair planes --size 3840x2160 --repeats 7 --output numpy reused device --json $OUT/matching-$1.json > $OUT/matching-$1.log 2>&1; echo "$1 exit $?"; }
for k in 1 2; do cp tmp_old_matching.py vsynth/matching.py; run committed-$k; cp /tmp/new_matching.py vsynth/matching.py; run trial-$k; done
timeout 120 python3 -m pytest -q -p no:cacheprovider -k cuda tests/test_matching.py tests/test_splatting.py > $OUT/tests.log 2>&1; echo "tests exit $?"
tail -2 $OUT/tests.log
for f in $OUT/matching-*.log; do echo "== $f"; grep -E "whole match|the first of those|: [0-9]+ ms" $f | head -6; done
