"""Rule strand_vae: train the strand VAE (resumes from its checkpoints)."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.prior import strand_vae

setup_logging(snakemake.log[0])
strand_vae(snakemake.input.dataset, snakemake.output.vae, dict(snakemake.params.config),
           device=snakemake.params.device, threads=snakemake.threads)
