#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Runs every libFuzzer target for a given time from its committed corpus
# (tests/fuzz/corpus/<name>/), then merges what it found back into a minimised corpus.
#
# usage: tests/fuzz/run_fuzzers.sh [-t SECONDS] [-j JOBS] [-n NAMES] [-u] [BUILD_DIR]
#   -t SECONDS  time per target (default 60)
#   -j JOBS     parallel libFuzzer workers per target (default 1)
#   -n NAMES    only these targets (comma-separated, without fuzz_: -n ply,npy); default all
#   -u          write the minimised merge back into tests/fuzz/corpus/<name>/ (to commit)
#   BUILD_DIR   a build configured with -DGVLA_BUILD_FUZZERS=ON (default build-fuzz)
# Prints, per target: executions, coverage (cov = edges, ft = features), corpus size and
# the seconds the run took.
# Exit status 1 when a target crashed (its reproducer is left in the work directory).
set -u
seconds=60 jobs=1 update=0 only=""
while getopts "t:j:n:u" opt; do
  case $opt in
    t) seconds=$OPTARG ;;
    j) jobs=$OPTARG ;;
    n) only=",$OPTARG," ;;
    u) update=1 ;;
    *) sed -n '2,14p' "$0"; exit 2 ;;
  esac
done
shift $((OPTIND - 1))
build=${1:-build-fuzz}
src=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d)
failed=0
printf '%-14s %12s %8s %8s %8s %8s\n' target execs cov ft corpus seconds
for bin in "$build"/fuzz/fuzz_*; do
  [ -x "$bin" ] || continue
  name=$(basename "$bin"); name=${name#fuzz_}
  [ -n "$only" ] && [ "${only#*,"$name",}" = "$only" ] && continue
  start=$SECONDS
  seeds="$src/corpus/$name"
  mkdir -p "$work/$name/found" "$work/$name/merged" "$work/$name/artifacts"
  [ -d "$seeds" ] && cp -r "$seeds"/. "$work/$name/found"/
  log="$work/$name/run.log"
  parallel=()
  [ "$jobs" -gt 1 ] && parallel=(-jobs="$jobs" -workers="$jobs")
  "$bin" -max_total_time="$seconds" -timeout=5 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
    "${parallel[@]}" -artifact_prefix="$work/$name/artifacts/" "$work/$name/found" >"$log" 2>&1
  rc=$?
  if [ "$jobs" -gt 1 ]; then cat fuzz-*.log >>"$log" 2>/dev/null; rm -f fuzz-*.log; fi
  execs=$(grep -E '^stat::number_of_executed_units' "$log" | awk '{s += $2} END {print s + 0}')
  # Minimise: keep the smallest set of inputs with the same coverage.
  "$bin" -merge=1 "$work/$name/merged" "$work/$name/found" >"$work/$name/merge.log" 2>&1
  cov=$(grep -oE 'cov: [0-9]+' "$work/$name/merge.log" | tail -1 | awk '{print $2}')
  ft=$(grep -oE 'ft: [0-9]+' "$work/$name/merge.log" | tail -1 | awk '{print $2}')
  files=$(find "$work/$name/merged" -type f | wc -l)
  printf '%-14s %12s %8s %8s %8s %8s\n' "$name" "$execs" "${cov:-?}" "${ft:-?}" "$files" $((SECONDS - start))
  if [ $rc -ne 0 ]; then
    failed=1
    echo "  $name FAILED (exit $rc): see $log and $work/$name/artifacts/"
  elif [ $update -eq 1 ] && [ "$files" -gt 0 ]; then
    rm -rf "$seeds" && mkdir -p "$seeds" && cp "$work/$name/merged"/* "$seeds"/
  fi
done
if [ $failed -eq 0 ]; then rm -rf "$work"; else echo "work directory kept: $work"; fi
exit $failed
