"""Rule tables: collect every evaluation CSV into the result tables."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.evaluate import tables

setup_logging(snakemake.log[0])
tables(list(snakemake.input.csvs), snakemake.output.csv, snakemake.output.md, snakemake.output.tex)
