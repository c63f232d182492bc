"""Rule landmarks: 68-point facial landmarks per view."""
from hairlib.pipeline import landmarks, setup_logging

setup_logging(snakemake.log[0])
landmarks(snakemake.input.scene, snakemake.output.landmarks, snakemake.params.backend, dict(snakemake.params.options))
