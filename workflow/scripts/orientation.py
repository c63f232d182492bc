"""Rule orientation: Gabor orientation maps (angle, variance, confidence) per view."""
from hairlib.pipeline.preprocess import orientation
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
orientation(snakemake.input.scene, snakemake.output.maps, dict(snakemake.params.config),
            masks_dir=snakemake.input.masks, threads=snakemake.threads)
