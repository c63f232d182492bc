"""Rule hairstyle_textures: latent scalp textures of training hairstyles."""
from hairlib.pipeline.prior import hairstyle_textures
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
hairstyle_textures(snakemake.input.vae, snakemake.output.textures, profile=snakemake.params.profile,
                   seed=int(snakemake.params.seed))
