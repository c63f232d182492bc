"""Rule diffusion_prior: train the EDM hairstyle prior (resumes from its checkpoints)."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.prior import diffusion_prior

setup_logging(snakemake.log[0])
diffusion_prior(snakemake.input.textures, snakemake.input.vae, snakemake.output.diffusion, dict(snakemake.params.config),
                device=snakemake.params.device, threads=snakemake.threads)
