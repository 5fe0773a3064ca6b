#!/usr/bin/env bash
# Faults and bad input on purpose: each case's exit code, stderr line count and first line.
#   bash benchmarks/faults.sh [WORKDIR]        (default: a fresh temporary folder)
# Uses the `gcil-jax` on PATH (PYTHON=... to run `python -m gcil_jax.cli` of another tree
# instead) and a tiny Four Rooms HER run; takes a few minutes on 2 CPU cores.
set -u
W=${1:-$(mktemp -d)}; mkdir -p "$W"; cd "$W" || exit 1
if [ -n "${PYTHON:-}" ]; then G() { "$PYTHON" -m gcil_jax.cli "$@"; }; else G() { gcil-jax "$@"; }; fi
PY=${PYTHON:-python}
TINY="--algo her --hidden 32,32 --n-envs 2 --updates-per-cycle 4 --cycles-per-chunk 2 --chunks-per-iter 2 --batch-size 32 --buffer-episodes 40"
rep() { printf '%-30s rc %s | %s stderr lines | %s\n' "$1" "$2" "$(grep -c . "$3")" "$(grep -v '^ ' "$3" | grep . | head -1 | cut -c1-150)"; }

G --help > /dev/null 2>&1; s=$(date +%s.%N); G --help > /dev/null 2>&1; e=$(date +%s.%N)
printf '%-30s %.2f s\n' "help (warm)" "$(echo "$e - $s" | bc)"
G train --dleta 3 > o 2> e; rep "argparse typo" $? e
G train $TINY --total-steps 7200 --out run > o 2> e; echo "piped run: rc $?, $(grep -c '^iteration' o) evaluation lines"
rm -rf two; (G train $TINY --total-steps 480000 --out two > a.o 2> a.e; echo $? > a.rc) & sleep 1
G train $TINY --total-steps 480000 --out two > b.o 2> b.e; echo $? > b.rc; wait
echo "two writers: first rc $(cat a.rc), second rc $(cat b.rc) | $(cat a.e b.e | grep . | head -1 | cut -c1-150)"
rm -rf live; (G train $TINY --total-steps 960000 --out live > l.o 2>&1 &); while [ ! -s live/metrics.jsonl ]; do sleep 0.5; done
G train --resume live > o 2> e; rep "resume of a live run" $? e; pkill -f "out live"; sleep 1
for kind in trunc flip; do
  rm -rf d_$kind; cp -r run d_$kind; f=$(ls -S d_$kind/checkpoints/6/state/ocdbt.process_0/d/* | head -1)
  if [ $kind = trunc ]; then truncate -s 100 "$f"; else "$PY" -c "
import sys, random
p = sys.argv[1]; b = bytearray(open(p, 'rb').read()); r = random.Random(3); n = len(b)
for _ in range(64): b[r.randrange(n // 2, n)] ^= 0xFF
open(p, 'wb').write(b)" "$f"; fi
  G eval d_$kind > o 2> e; rep "eval, checkpoint $kind" $? e
done
rm -rf full; (ulimit -f 60; G train $TINY --total-steps 4800 --out full > o 2> e); rep "full disk (ulimit -f 60)" $? e
G demos --n 4 --out good.npz > /dev/null 2>&1
"$PY" -c "
import numpy as np, os
z = dict(np.load('good.npz'))
np.save('arr.npy', z['states']); open('rand.npz', 'wb').write(os.urandom(5000))
b = dict(z); s = b['states'].copy(); s[1, 3] = [100.0, 0.0]; b['states'] = s; np.savez('offmap.npz', **b)
b = dict(z); a = b['actions'].copy(); a[2, 5, 1] = 1e30; b['actions'] = a; np.savez('hugeact.npz', **b)"
mkdir -p adir
for f in adir arr.npy rand.npz offmap.npz hugeact.npz; do
  rm -rf dm; G train $TINY --algo bc --demos $f --total-steps 2400 --out dm > o 2> e; rep "--demos $f" $? e; done
touch afile; s=$(date +%s); G train $TINY --total-steps 2400 --out afile > o 2> e; rc=$?
echo "--out a file: rc $rc after $(( $(date +%s) - s )) s | $(grep . e | tail -1 | cut -c1-140)"
G train --resume run --algo bc --seeds 3 --hidden 32 --total-steps 7200 > o 2> e; rep "resume, contradicting flags" $? e
G train --env block_pusher --walls refuse --print-config > o 2> e; rep "--walls on block_pusher" $? e
G train --pusher-dynamics light --print-config > o 2> e; rep "--pusher-dynamics on four_rooms" $? e
G train $TINY --total-steps 2400 --out '' > o 2> e; rep "--out ''" $? e
G train --delta 5 --print-config > o 2> e; rep "--delta 5" $? e
for kind in torn empty; do
  rm -rf m_$kind; cp -r run m_$kind
  if [ $kind = torn ]; then head -c 150 run/metrics.jsonl > m_$kind/metrics.jsonl; else : > m_$kind/metrics.jsonl; fi
  G train --resume m_$kind --total-steps 9600 > o 2> e; rc=$?
  echo "metrics $kind, resume: rc $rc, $(grep -c . m_$kind/metrics.jsonl) rows after one more iteration"
done
rm -rf ow; cp -r run ow; mkdir -p ow/tb; echo x > ow/tb/old; echo x > ow/coverage_map.png
G train $TINY --total-steps 2400 --out ow --overwrite > o 2> e; echo "--overwrite: rc $?, left: $(ls ow | tr '\n' ' ')"
