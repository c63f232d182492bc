"""Rule frames: select sharp, evenly spread frames of a video (issue #4)."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.scene import video_frames

setup_logging(snakemake.log[0])
video_frames(snakemake.params.video, snakemake.output.frames, dict(snakemake.params.config))
