#!/usr/bin/env bash
# Fourier width 256 (the authors' fields) against the hash grid at the paper's views and
# resolutions (Spot, 4 views, renders 64/256, both stages every step, mock scorers), side by side
# in one run: a process per setting, so each peak resident memory is its own.
#   bench/field_table.sh [build-dir]  ->  a markdown table on stdout
# PB_BENCH_THREADS=1 (the default here) runs every setting on one thread, OpenBLAS's included:
# on a shared machine spinning workers make multi-threaded wall times meaningless.
set -euo pipefail
build="${1:-build}"
bench="$build/bench/edit_step_bench"
export PB_BENCH_THREADS="${PB_BENCH_THREADS:-1}"
if [ "$PB_BENCH_THREADS" = 1 ]; then export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1; fi
echo "threads: $PB_BENCH_THREADS"
echo "| setting | step (wall) | step (CPU) | fields forward | backward | Adam | parameters | peak RSS |"
echo "|---|---|---|---|---|---|---|---|"
for filter in PaperHashGrid_Surface PaperHashGrid_Texel Paper_Surface Paper_Texel; do
  log="$(mktemp)"
  /usr/bin/time -v "$bench" --benchmark_filter="BM_EditStep_${filter}/" --benchmark_format=json \
    >"$log.json" 2>"$log"
  rss_kb="$(awk -F': ' '/Maximum resident set size/ {print $2}' "$log")"
  python3 - "$log.json" "$filter" "$rss_kb" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
b = j["benchmarks"][0]
unit = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[b["time_unit"]]
name = {"PaperHashGrid_Surface": "hash grid (paper-hashgrid), surface",
        "PaperHashGrid_Texel": "hash grid (paper-hashgrid), texel",
        "Paper_Surface": "Fourier width 256 (paper), surface",
        "Paper_Texel": "Fourier width 256 (paper), texel"}[sys.argv[2]]
print(f"| {name} | {b['real_time'] * unit:.3g} s | {b['cpu_time'] * unit:.3g} s | {b['fwd_s']:.3g} s | "
      f"{b['bwd_s']:.3g} s | {b['adam_s']:.3g} s | {b['params'] / 1e6:.2f} M | {int(sys.argv[3]) / 1024:.0f} MiB |")
PY
  rm -f "$log" "$log.json"
done
