#!/usr/bin/env bash
# A 4-point x 5-seed Four Rooms sweep as one program (gcil-jax sweep) against the same 4 points
# trained one after another (4 x gcil-jax train), each from a cold compilation cache; writes
# benchmarks/sweep/sweep_vs_sequential.json. Usage: bash benchmarks/sweep_vs_sequential.sh [TOTAL_STEPS]
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-120000}
WORK=$(mktemp -d)
OUT=benchmarks/sweep/sweep_vs_sequential.json
now() { date +%s.%N; }
export GCIL_JAX_CACHE_DIR=$WORK/cache_sweep
t0=$(now)
gcil-jax sweep --env four_rooms --grid 'delta=0.1,0.3 actor_lr=3e-4,1e-3' --seeds 5 --total-steps "$STEPS" \
  --out "$WORK/sweep" --no-progress > "$WORK/sweep.log" 2>&1
t1=$(now)
export GCIL_JAX_CACHE_DIR=$WORK/cache_seq
for d in 0.1 0.3; do for lr in 3e-4 1e-3; do
  gcil-jax train --env four_rooms --delta $d --actor-lr $lr --seeds 5 --total-steps "$STEPS" \
    --out "$WORK/seq_${d}_${lr}" --no-progress >> "$WORK/seq.log" 2>&1
done; done
t2=$(now)
python - "$t0" "$t1" "$t2" "$STEPS" "$WORK" "$OUT" <<'PY'
import json, os, platform, sys, glob
t0, t1, t2 = map(float, sys.argv[1:4]); steps, work, out = int(sys.argv[4]), sys.argv[5], sys.argv[6]
comp = lambda f: [float(l.split("compiled chunk in ")[1].split(" s")[0]) for l in open(f) if "compiled chunk in" in l]
def finals(pattern):
    res = {}
    for m in sorted(glob.glob(pattern)):
        rows = [json.loads(l) for l in open(m)]
        res[os.path.basename(os.path.dirname(m))] = round(rows[-1]["coverage"], 4)
    return res
r = {"command": "bash benchmarks/sweep_vs_sequential.sh " + str(steps), "machine": f"{platform.machine()}, {os.cpu_count()} cores",
     "points": 4, "seeds": 5, "total_steps": steps,
     "sweep_s": round(t1 - t0, 1), "sequential_s": round(t2 - t1, 1), "speedup": round((t2 - t1) / (t1 - t0), 2),
     "sweep_compile_s": comp(f"{work}/sweep.log"), "sequential_compile_s": comp(f"{work}/seq.log"),
     "sweep_final_coverage": finals(f"{work}/sweep/*/metrics.jsonl"),
     "sequential_final_coverage": finals(f"{work}/seq_*/metrics.jsonl")}
os.makedirs(os.path.dirname(out), exist_ok=True)
json.dump(r, open(out, "w"), indent=2)
print(json.dumps(r, indent=2))
PY
