#!/usr/bin/env bash
# `make run` on a fresh clone, with the stamps benchmarks/make_run_report.py reads:
#   benchmarks/make_run_fresh.sh /work/main /work/run3
#   .venv/bin/python benchmarks/make_run_report.py /work/run3 benchmarks/reports/make_run_preview_<commit> --stamps /work/run3
set -u
src=${1:?source repository}; dst=${2:?clone folder (must not exist)}
rm -rf "$dst"
git clone -q "$src" "$dst" || exit 1
git -C "$dst" rev-parse --short HEAD > "$dst.commit"
. "$(dirname "$0")/_make_run_stamps.sh"
stamped_make_run "$dst" "$dst"
