"""Rule strand_dataset: aligned training strands of the strand VAE."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.prior import strand_dataset

setup_logging(snakemake.log[0])
strand_dataset(snakemake.output.dataset, dict(snakemake.params.config))
