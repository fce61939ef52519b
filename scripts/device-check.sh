#!/usr/bin/env bash
# Device check for a session lent the GPU machine (no Rust toolchain there): runs a release
# binary built here, checks CPU/GPU agreement through the CLI and benchmarks the real GPU.
#
# Here:   cargo build --release && mkdir -p .devbin && cp target/release/psonn .devbin/
#         (and the Vulkan loader in .gl/, see the device tool's README)
# There:  bash scripts/device-check.sh .devbin/psonn "$OUT"     (the timeouts sum to under 10 minutes)
#
# Every objective of the backend seam: the network's E_T (train, sweep, bench: every kernel
# shape) and the SCARA W(K) have kernels and are compared and timed; the press (a host objective)
# runs once on the GPU backend to show it runs on the CPU with its notice.
set -uo pipefail
bin=${1:?usage: device-check.sh PSONN_BINARY OUT_DIR}
dest=${2:?usage: device-check.sh PSONN_BINARY OUT_DIR}
mkdir -p "$dest"
# Everything goes to a work folder, packed into one archive at the end (the device tool returns
# at most 8 files); the headline files are copied beside it.
out=$(mktemp -d)
if [ -d .gl ]; then for f in .gl/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
export WGPU_BACKEND=vulkan
nvidia-smi >"$out/nvidia-smi.txt" 2>&1 || true
# Where the time goes: a line per step, seconds since the start (timings.txt); every command has
# a timeout so one hung step cannot take the whole lease.
start=$(date +%s)
step() { echo "$(( $(date +%s) - start ))s $*" >>"$out/timings.txt"; }
step start

# Agreement: the paper's run and a 2-20-20-2 run on both backends; the summaries and
# convergence curves are compared afterwards (bit-identical is a lavapipe property; on a real
# GPU the per-iteration global best is expected within a few ULP early and may drift later).
for backend in cpu gpu; do
  timeout 120 "$bin" train --backend "$backend" --quiet --out "$out/paper-$backend" --seed 1 || echo "train $backend failed" >>"$out/errors.txt"
  timeout 120 "$bin" train --backend "$backend" --quiet --layers 2,20,20,2 --iterations 300 --out "$out/deep-$backend" --seed 2 || echo "deep $backend failed" >>"$out/errors.txt"
  # Fast numerics (FMA): row 0 (the initial swarm's best) checks the fitness bound on hardware,
  # 2e-6 relative, i.e. up to about 17-34 ULP; later rows drift apart as PSO amplifies it.
  timeout 120 "$bin" train --backend "$backend" --quiet --numerics fast --iterations 300 --out "$out/paper-fast-$backend" --seed 1 || echo "fast $backend failed" >>"$out/errors.txt"
done
step agreement runs done
# Kernel shapes: the same 300-iteration run in each (bit-identical on lavapipe; on hardware the
# compiler may round each kernel differently, so this measures how close they stay).
for kernel in workgroup thread split; do
  timeout 120 "$bin" train --backend gpu --gpu-kernel "$kernel" --quiet --iterations 300 --out "$out/shape-$kernel-gpu" --seed 1 || echo "shape $kernel failed" >>"$out/errors.txt"
done
timeout 120 "$bin" train --backend cpu --quiet --iterations 300 --out "$out/shape-cpu-cpu" --seed 1 || echo "shape cpu failed" >>"$out/errors.txt"
python3 - "$out" >"$out/agreement.txt" 2>&1 <<'PY'
import csv, json, struct, sys
out = sys.argv[1]
def ulp(a, b):
    ia = struct.unpack('<i', struct.pack('<f', a))[0]; ib = struct.unpack('<i', struct.pack('<f', b))[0]
    return abs(ia - ib)
pairs = [(f"{c}-cpu", f"{c}-gpu") for c in ("paper", "deep", "paper-fast")]
pairs += [("shape-cpu-cpu", f"shape-{k}-gpu") for k in ("workgroup", "thread", "split")]
for cpu, gpu in pairs:
    case = gpu
    try:
        c = [float(r["e_t"]) for r in csv.DictReader(open(f"{out}/{cpu}/convergence.csv"))]
        g = [float(r["e_t"]) for r in csv.DictReader(open(f"{out}/{gpu}/convergence.csv"))]
        agreement = json.load(open(f"{out}/{gpu}/summary.json"))["backend"].get("agreement")
    except (OSError, ValueError, KeyError) as e:
        print(case, "missing:", e); continue
    gaps = [ulp(a, b) for a, b in zip(c, g)]
    first = next((i for i, x in enumerate(gaps) if x > 4), None)
    print(f"{case} ({agreement}): iterations {len(c)-1}; initial gap {gaps[0]} ULP; max gap {max(gaps)} ULP; first > 4 ULP at {first}; final cpu {c[-1]:.9g} gpu {g[-1]:.9g}")
PY

step shape runs done
# Shaders on hardware: SCARA W(K) through the GPU vs the CPU twin, and a batched sweep.
timeout 120 "$bin" tune scara --backend gpu --joint 1 --particles 45 --iterations 50 --json --out "$out/scara-gpu" >"$out/scara-gpu.json" 2>>"$out/errors.txt"
timeout 120 "$bin" tune scara --backend cpu --joint 1 --particles 45 --iterations 50 --json --out "$out/scara-cpu" >"$out/scara-cpu.json" 2>>"$out/errors.txt"
( time timeout 150 "$bin" sweep --backend gpu --quiet --particles 45,450,4500 --hidden 10,20 --seeds 4 --iterations 500 --out "$out/sweep-batched" ) 2>"$out/sweep-batched.time"
( time timeout 150 "$bin" sweep --backend gpu --quiet --no-batch --particles 45,450,4500 --hidden 10,20 --seeds 4 --iterations 500 --out "$out/sweep-alone" ) 2>"$out/sweep-alone.time"

timeout 60 "$bin" tune press --backend gpu --particles 6 --iterations 4 --out "$out/press-gpu" >"$out/press-gpu.txt" 2>&1 || echo "press on gpu failed" >>"$out/errors.txt"
step scara, press and sweeps done
# Speed: resident PSO loop, CPU vs GPU in one run.
timeout 300 "$bin" bench --json --particles 45,1000,10000,100000,1000000 --samples 120 --budget-seconds 3 --out "$out/bench" >"$out/bench.json" 2>"$out/bench.err"
timeout 120 "$bin" bench --json --particles 45,450,4500,45000 --samples 60 --hidden 5,10,20,40 --budget-seconds 1 --out "$out/bench-break-even" >"$out/bench-break-even.json" 2>>"$out/bench.err"
timeout 120 "$bin" bench --json --backend gpu --particles 45 --samples 60 --iterations 500 --out "$out/bench-paper" >"$out/bench-paper.json" 2>>"$out/bench.err"
timeout 120 "$bin" bench --json --numerics fast --particles 45,100000,1000000 --samples 120 --budget-seconds 2 --out "$out/bench-fast" >"$out/bench-fast.json" 2>>"$out/bench.err"
step benches done
# Kernel shapes by size (to set THREAD_SHAPE_MIN_PARTICLES and SPLIT_SHAPE_MAX_PARTICLES from
# data): each shape at swarm sizes around the thresholds, and a small swarm on 100,000 samples.
for kernel in workgroup thread split; do
  timeout 60 "$bin" bench --json --backend gpu --gpu-kernel "$kernel" --particles 45,4096,65536,1000000 --samples 120 --budget-seconds 1 --out "$out/bench-$kernel" >"$out/bench-$kernel.json" 2>>"$out/bench.err"
  timeout 40 "$bin" bench --json --backend gpu --gpu-kernel "$kernel" --particles 45,1000 --samples 100000 --budget-seconds 2 --out "$out/bench-$kernel-long" >"$out/bench-$kernel-long.json" 2>>"$out/bench.err"
done
# Wide nets (neurons over the lanes, activations in workgroup memory) beside a 64-wide one.
timeout 60 "$bin" bench --json --backend gpu --particles 45,4096 --samples 120 --hidden 64,128,512 --budget-seconds 1 --out "$out/bench-wide" >"$out/bench-wide.json" 2>>"$out/bench.err"
python3 - "$out" >"$out/shapes.txt" 2>&1 <<'PY'
import json, sys
out = sys.argv[1]
files = [f"bench-{k}{s}" for k in ("workgroup", "thread", "split") for s in ("", "-long")]
for name in files + ["bench-wide"]:
    try:
        rows = json.load(open(f"{out}/{name}.json"))["rows"]
    except (OSError, ValueError, KeyError) as e:
        print(name, "missing:", e); continue
    for r in rows:
        net = "-".join(map(str, r["layers"]))
        print(f"{r['kernel']:<10} {net:<9} {r['particles']:>8} x {r['samples']:>6}: {r['forward_passes_per_s']:.3e} fwd/s, {r['seconds_per_iteration']:.3e} s/iteration")
PY
step shape benches done
ls -R "$out" >"$out/files.txt"
tar czf "$dest/device-check.tgz" -C "$out" .
cp "$out/agreement.txt" "$out/shapes.txt" "$out/timings.txt" "$out/bench.json" "$out/bench-break-even.json" "$out/bench-fast.json" "$out/files.txt" "$dest/" 2>/dev/null || true
