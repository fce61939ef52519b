#!/usr/bin/env bash
# Benchmarks psonn on a machine with a GPU and checks there that the GPU agrees with the CPU
# backend, with a release binary built elsewhere (the machine needs no Rust toolchain).
#
#   cargo build --release            # where the sources are
#   scripts/gpu-bench.sh target/release/psonn OUT_DIR
#
# What it measures, most important first, each step inside what is left of the budget:
#   1. that a hardware adapter exists (it stops here, exit 3, when there is none);
#   2. the paper's run (45 particles, 2-20-2, 60 samples) on the CPU and the GPU in one bench:
#      the ratio of the two;
#   3. the simulation kernels (narx_sim.wgsl and ss_sim.wgsl, the 2-state model with f and g of
#      10 neurons; one invocation per particle over 1,000 steps) beside the CPU's figure at 1,000
#      to 100,000 particles: where a GPU's scale should pay most;
#   4. the resident loop from 45 to 1,000,000 particles, CPU and GPU;
#   5. agreement: the paper's run, a 2-20-20-2 run and a fused (fast) run on both backends,
#      their per-iteration global bests compared in ULP (agreement.txt);
#   6. the break-even grid, fused numerics, the kernel shapes by size, wide layers, the SCARA
#      objective, batched against single sweeps, the press on a GPU backend.
#
# Environment:
#   PSONN_BENCH_BUDGET       seconds for the whole run (default 540); a step never runs past it,
#                            and a step with less than 5 s left is skipped and says so
#   PSONN_BENCH_SIZES        full (default) or small: sizes a CPU driver (lavapipe) can run in
#                            seconds, to check the script itself
#   PSONN_BENCH_SOFTWARE_OK  1: go on without a hardware adapter (the figures are then a CPU
#                            driver's, not a GPU's)
#   PSONN_BENCH_DEBS         a folder of Debian packages to unpack first (libvulkan1 and the
#                            like, on a machine that lacks the Vulkan loader)
#
# Written into OUT_DIR as each step ends, so a run stopped at any point keeps what it measured:
# results.jsonl (one line per step: name, exit code, seconds, and the JSON the command printed),
# timings.txt, agreement.txt, nvidia-smi.txt, errors.txt; and at the end runs.tgz, every
# step's output folder.
set -uo pipefail
bin=${1:?usage: gpu-bench.sh PSONN_BINARY OUT_DIR}
dest=${2:?usage: gpu-bench.sh PSONN_BINARY OUT_DIR}
budget=${PSONN_BENCH_BUDGET:-540}
sizes=${PSONN_BENCH_SIZES:-full}
mkdir -p "$dest"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# A machine without the Vulkan loader: its Debian packages, unpacked first.
if [[ -n ${PSONN_BENCH_DEBS:-} ]]; then for f in "$PSONN_BENCH_DEBS"/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
export WGPU_BACKEND=${WGPU_BACKEND:-vulkan}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$work}
nvidia-smi >"$dest/nvidia-smi.txt" 2>&1 || echo "no nvidia-smi" >"$dest/nvidia-smi.txt"
: >"$dest/results.jsonl"
: >"$dest/errors.txt"
start=$(date +%s)
elapsed() { echo $(($(date +%s) - start)); }
echo "0s start (budget ${budget}s, sizes $sizes)" >"$dest/timings.txt"

# measure NAME LIMIT CMD...: runs CMD (a psonn command whose --json summary goes to stdout)
# with a timeout of LIMIT seconds or what is left of the budget, and appends its record.
measure() {
  local name=$1 limit=$2
  shift 2
  local left=$((budget - $(elapsed)))
  if ((left < 5)); then
    echo "$(elapsed)s $name: skipped, the budget is spent" >>"$dest/timings.txt"
    printf '{"name":"%s","skipped":"budget spent"}\n' "$name" >>"$dest/results.jsonl"
    return
  fi
  ((limit > left)) && limit=$left
  local t0
  t0=$(date +%s)
  timeout "$limit" "$@" >"$work/$name.json" 2>"$work/$name.err"
  local rc=$?
  local result
  result=$(tr -d '\n' <"$work/$name.json")
  [[ $result == \{* || $result == \[* ]] || result=null
  printf '{"name":"%s","rc":%d,"seconds":%d,"limit":%d,"result":%s}\n' \
    "$name" "$rc" "$(($(date +%s) - t0))" "$limit" "$result" >>"$dest/results.jsonl"
  echo "$(elapsed)s $name rc=$rc (limit ${limit}s)" >>"$dest/timings.txt"
  if ((rc != 0)); then
    { echo "== $name (rc $rc)"; tail -n 5 "$work/$name.err"; } >>"$dest/errors.txt"
  fi
}

if [[ $sizes == small ]]; then
  paper_iterations=50 sim_particles=100,400 sim_steps=50 loop_particles=45,400 agree_iterations=100
  grid_particles=45,450 grid_hidden=5,10 shape_particles=45,1000 long_samples=200 wide_hidden=64
  sweep_particles=10,20 sweep_iterations=30 budget_s=0.3
else
  paper_iterations=500 sim_particles=1000,10000,100000 sim_steps=1000
  loop_particles=45,1000,10000,100000,1000000 agree_iterations=5000 grid_particles=45,450,4500,45000
  grid_hidden=5,10,20,40 shape_particles=45,4096,65536,1000000 long_samples=100000
  wide_hidden=64,128,512 sweep_particles=45,450,4500 sweep_iterations=500 budget_s=2
fi

# 1. A hardware adapter, or stop: a CPU driver's figures say nothing about a GPU.
measure adapter 60 "$bin" train --backend gpu --iterations 1 --particles 4 --json --out "$work/adapter"
kind=$(grep -o '"kind": *"[a-z-]*"' "$work/adapter.json" | head -n 1 | grep -o '[a-z-]*"$' | tr -d '"')
if [[ $kind != gpu ]]; then
  echo "no hardware GPU adapter (backend kind: ${kind:-none}; see errors.txt)" >>"$dest/timings.txt"
  if [[ ${PSONN_BENCH_SOFTWARE_OK:-0} != 1 ]]; then
    echo "gpu-bench: no hardware GPU adapter found (kind '${kind:-none}'); set PSONN_BENCH_SOFTWARE_OK=1 to measure a CPU driver anyway" >&2
    exit 3
  fi
fi

# 2. The paper's run, both backends in one bench: the ratio.
measure paper 120 "$bin" bench --json --particles 45 --samples 60 --iterations "$paper_iterations" --out "$work/paper"
# 3. The simulation kernel beside the CPU's figure.
measure simulation 150 "$bin" bench --json --fit simulation --particles "$sim_particles" --samples "$sim_steps" --budget-seconds "$budget_s" --out "$work/simulation"
measure state-space 150 "$bin" bench --json --fit simulation --model ss --states 2 --particles "$sim_particles" --samples "$sim_steps" --budget-seconds "$budget_s" --out "$work/state-space"
# 4. The resident loop by swarm size.
measure loop 200 "$bin" bench --json --particles "$loop_particles" --samples 120 --budget-seconds "$budget_s" --out "$work/loop"

# 5. Agreement: per-iteration global bests of the same runs on both backends.
for backend in cpu gpu; do
  measure "agree-paper-$backend" 120 "$bin" train --backend "$backend" --json --iterations "$agree_iterations" --seed 1 --out "$work/agree-paper-$backend"
  measure "agree-deep-$backend" 120 "$bin" train --backend "$backend" --json --layers 2,20,20,2 --iterations 300 --seed 2 --out "$work/agree-deep-$backend"
  measure "agree-fast-$backend" 120 "$bin" train --backend "$backend" --json --numerics fast --iterations 300 --seed 1 --out "$work/agree-fast-$backend"
done
python3 - "$work" >"$dest/agreement.txt" 2>&1 <<'PY'
import csv, json, struct, sys
work = sys.argv[1]
def ulp(a, b):
    ia = struct.unpack('<i', struct.pack('<f', a))[0]; ib = struct.unpack('<i', struct.pack('<f', b))[0]
    return abs(ia - ib)
for case in ("paper", "deep", "fast"):
    cpu, gpu = f"{work}/agree-{case}-cpu", f"{work}/agree-{case}-gpu"
    try:
        c = [float(r["e_t"]) for r in csv.DictReader(open(f"{cpu}/convergence.csv"))]
        g = [float(r["e_t"]) for r in csv.DictReader(open(f"{gpu}/convergence.csv"))]
        agreement = json.load(open(f"{gpu}/summary.json"))["backend"]["agreement"]
    except (OSError, ValueError, KeyError) as e:
        print(case, "missing:", e); continue
    gaps = [ulp(a, b) for a, b in zip(c, g)]
    first = next((i for i, x in enumerate(gaps) if x > 4), None)
    print(f"{case} ({agreement}): iterations {len(c)-1}; initial gap {gaps[0]} ULP; max gap {max(gaps)} ULP; first > 4 ULP at {first}; final cpu {c[-1]:.9g} gpu {g[-1]:.9g}")
PY
echo "$(elapsed)s agreement compared" >>"$dest/timings.txt"

# 6. The rest, as the budget allows.
measure break-even 120 "$bin" bench --json --particles "$grid_particles" --samples 60 --hidden "$grid_hidden" --budget-seconds "$budget_s" --out "$work/break-even"
measure fast 120 "$bin" bench --json --numerics fast --particles "$loop_particles" --samples 120 --budget-seconds "$budget_s" --out "$work/fast"
for kernel in workgroup thread split; do
  measure "shape-$kernel" 60 "$bin" bench --json --backend gpu --gpu-kernel "$kernel" --particles "$shape_particles" --samples 120 --budget-seconds "$budget_s" --out "$work/shape-$kernel"
  measure "shape-$kernel-long" 40 "$bin" bench --json --backend gpu --gpu-kernel "$kernel" --particles 45 --samples "$long_samples" --budget-seconds "$budget_s" --out "$work/shape-$kernel-long"
done
measure wide 60 "$bin" bench --json --backend gpu --particles 45 --samples 120 --hidden "$wide_hidden" --budget-seconds "$budget_s" --out "$work/wide"
for backend in gpu cpu; do
  measure "scara-$backend" 120 "$bin" tune scara --backend "$backend" --joint 1 --particles 45 --iterations 50 --json --out "$work/scara-$backend"
done
measure sweep-batched 150 "$bin" sweep --backend gpu --json --particles "$sweep_particles" --hidden 10,20 --seeds 4 --iterations "$sweep_iterations" --out "$work/sweep-batched"
measure sweep-alone 150 "$bin" sweep --backend gpu --json --no-batch --particles "$sweep_particles" --hidden 10,20 --seeds 4 --iterations "$sweep_iterations" --out "$work/sweep-alone"
measure press-on-gpu 60 "$bin" tune press --backend gpu --particles 6 --iterations 4 --json --out "$work/press-on-gpu"

echo "$(elapsed)s done" >>"$dest/timings.txt"
tar czf "$dest/runs.tgz" -C "$work" . 2>/dev/null
