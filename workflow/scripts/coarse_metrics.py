"""Rule coarse_metrics: every Stage I figure of one synthetic subject against its ground truth."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.surface import coarse_metrics

setup_logging(snakemake.log[0])
coarse_metrics(snakemake.input.coarse, snakemake.input.surface, snakemake.input.scene, snakemake.input.orientation,
               snakemake.output.metrics, snakemake.wildcards.subject)
