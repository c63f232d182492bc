"""Rule landmarks: 68-point facial landmarks per view."""
from hairlib.pipeline.preprocess import landmarks
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
landmarks(snakemake.input.scene, snakemake.output.landmarks, dict(snakemake.params.config), venv=snakemake.params.venv)
