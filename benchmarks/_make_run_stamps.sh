# Sourced by make_run_fresh.sh and make_run_incremental.sh: `stamped_make_run RUN STAMPS` runs
# `make run` in RUN with the stamps benchmarks/make_run_report.py reads (STAMPS.{start,end,rc,log,stat_*}).
stamped_make_run() {
  local run=$1 stamps=$2
  date -u +%Y-%m-%dT%H:%M:%S+00:00 > "$stamps.start"
  head -1 /proc/stat > "$stamps.stat_start"
  ( cd "$run" && make run ) > "$stamps.log" 2>&1
  echo $? > "$stamps.rc"
  head -1 /proc/stat > "$stamps.stat_end"
  date -u +%Y-%m-%dT%H:%M:%S+00:00 > "$stamps.end"
}
