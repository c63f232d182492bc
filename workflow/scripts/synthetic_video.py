"""Rule synthetic_video: render a synthetic orbit video with ground truth (issue #4)."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.scene import synthetic_video

setup_logging(snakemake.log[0])
synthetic_video(snakemake.output.source, dict(snakemake.params.settings))
