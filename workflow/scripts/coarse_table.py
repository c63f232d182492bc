"""Rule coarse_table: one row per subject of the Stage I figures in results/tables/coarse.{csv,md,tex}."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.surface import coarse_table

setup_logging(snakemake.log[0])
coarse_table(list(snakemake.input.metrics), snakemake.output.csv, snakemake.output.md, snakemake.output.tex)
