#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Benchmark C1: CPU seconds (user + sys) and peak memory (maximum resident set size) of
# `g++ -std=c++20 -O2 -c` on
#   (a) a file that includes only <gvla/gvla.hpp>            (benchmarks/compile/umbrella.cpp)
#   (b) examples/custom_backend/main.cpp                    (a host plugging two backends into the pipeline)
#   (c) a file that includes only the geometry headers      (benchmarks/compile/geometry.cpp)
#   (b') examples/custom_backend/main.cpp against gvla::compiled (-DGVLA_SEPARATE_COMPILATION:
#        the headers without the compiled functions' bodies)
#   and, once per run, the library itself (src/gvla_compiled.cpp, what gvla::compiled builds)
# against the reference, a file that includes <Eigen/Geometry>, compiled in the same run
# (benchmarks/compile/eigen_reference.cpp). Each is compiled --runs times (default 3) in
# turn; the medians and their ratios to the reference are printed.
#
# Usage: benchmarks/compile_time.sh [--runs N] [--cxx g++]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=3
cxx=${CXX:-g++}
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs=$2; shift 2 ;;
    --cxx) cxx=$2; shift 2 ;;
    *) echo "usage: $0 [--runs N] [--cxx COMPILER]" >&2; exit 2 ;;
  esac
done
[ -x /usr/bin/time ] || { echo "needs /usr/bin/time (apt-get install time)" >&2; exit 2; }
eigen_inc=$(pkg-config --cflags-only-I eigen3 2>/dev/null || echo -I/usr/include/eigen3)
flags=(-std=c++20 -O2 -Iinclude $eigen_inc -c -o /dev/null)
declare -A files=([reference]=benchmarks/compile/eigen_reference.cpp [umbrella]=benchmarks/compile/umbrella.cpp
                  [custom_backend]=examples/custom_backend/main.cpp [geometry]=benchmarks/compile/geometry.cpp
                  [custom_compiled]=examples/custom_backend/main.cpp [library]=src/gvla_compiled.cpp)
declare -A extra=([custom_compiled]=-DGVLA_SEPARATE_COMPILATION [library]=-DGVLA_SEPARATE_COMPILATION)
order=(reference umbrella custom_backend geometry custom_compiled library)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for ((r = 0; r < runs; ++r)); do
  for name in "${order[@]}"; do
    /usr/bin/time -f "%U %S %M" -o "$tmp/t" "$cxx" "${flags[@]}" ${extra[$name]:-} "${files[$name]}"
    read -r u s m <"$tmp/t"
    echo "$u $s $m" >>"$tmp/$name"
  done
done
median() { sort -n | awk '{a[NR] = $1} END {print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }
ref_cpu=$(awk '{print $1 + $2}' "$tmp/reference" | median)
ref_mb=$(awk '{print $3 / 1024}' "$tmp/reference" | median)
printf "%-16s %10s %8s %10s %8s\n" "file" "cpu s" "x ref" "peak MB" "x ref"
for name in "${order[@]}"; do
  cpu=$(awk '{print $1 + $2}' "$tmp/$name" | median)
  mb=$(awk '{print $3 / 1024}' "$tmp/$name" | median)
  awk -v n="$name" -v c="$cpu" -v m="$mb" -v rc="$ref_cpu" -v rm="$ref_mb" \
    'BEGIN {printf "%-16s %10.2f %8.2f %10.0f %8.2f\n", n, c, c / rc, m, m / rm}'
done
echo "($runs runs each, medians; $("$cxx" --version | head -1))"
