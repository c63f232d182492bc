"""Rule colmap: structure from motion on the selected frames (issue #4)."""
from hairlib.pipeline import setup_logging
from hairlib.preprocess import run_colmap

setup_logging(snakemake.log[0])
run_colmap(snakemake.input.frames, snakemake.output.scene)
