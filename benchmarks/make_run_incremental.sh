#!/usr/bin/env bash
# `make run` again in the clone of an earlier make run, after fast-forwarding it to the source's HEAD:
# only the jobs whose code, parameters or inputs changed rerun (issue #14's exact reruns). The dry
# run's job list goes to STAMPS.dryrun; the other stamps are make_run_fresh.sh's, so
# benchmarks/make_run_report.py reads them:
#   benchmarks/make_run_incremental.sh /work/main /work/run8 /work/run8_dcd3ed5
#   .venv/bin/python benchmarks/make_run_report.py /work/run8 benchmarks/reports/make_run_preview_<commit> --stamps /work/run8_dcd3ed5
set -u
src=${1:?source repository}; run=${2:?clone of an earlier make run}; stamps=${3:?stamp prefix}
test -d "$run/results" || { echo "error: $run has no results/ (run make_run_fresh.sh first)"; exit 1; }
git -C "$run" pull -q --ff-only "$src" HEAD || exit 1
git -C "$run" rev-parse --short HEAD > "$stamps.commit"
( cd "$run" && .venv/bin/snakemake -n --cores 2 --configfile config.yaml ) > "$stamps.dryrun" 2>&1
. "$(dirname "$0")/_make_run_stamps.sh"
stamped_make_run "$run" "$stamps"
