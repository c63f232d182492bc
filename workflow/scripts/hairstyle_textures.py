"""Rule hairstyle_textures: latent scalp textures of training hairstyles."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.prior import hairstyle_textures

setup_logging(snakemake.log[0])
hairstyle_textures(snakemake.input.vae, snakemake.output.textures, dict(snakemake.params.config),
                   device=snakemake.params.device, threads=snakemake.threads)
