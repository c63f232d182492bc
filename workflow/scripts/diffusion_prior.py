"""Rule diffusion_prior: train the EDM hairstyle prior (resumes from its checkpoints)."""
from hairlib.pipeline.prior import diffusion_prior
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
diffusion_prior(snakemake.input.textures, snakemake.input.vae, snakemake.output.diffusion,
                profile=snakemake.params.profile, device=snakemake.params.device, seed=int(snakemake.params.seed))
