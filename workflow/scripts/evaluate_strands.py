"""Rule evaluate_strands: strand precision / recall / F-score and Chamfer against ground truth."""
from hairlib.pipeline.evaluate import evaluate
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
evaluate(snakemake.input.pred, snakemake.input.scene, snakemake.wildcards.subject, snakemake.wildcards.method,
         snakemake.output.csv, dict(snakemake.params.settings), threads=snakemake.threads)
