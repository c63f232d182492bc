"""Rules h3ds_table and runtime_table: the batch's own tables (results/tables/{h3ds,runtime}.*)."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline import report as R

setup_logging(snakemake.log[0])
out = snakemake.output
if snakemake.rule == "h3ds_table":
    R.table_h3ds(list(snakemake.input.csvs), out.csv, out.md, out.tex)
elif snakemake.rule == "runtime_table":
    R.table_runtime(snakemake.params.bench_dir, out.csv, out.md, out.tex, out.png)
else:
    raise ValueError(f"report_tables.py: unknown rule {snakemake.rule!r}")
