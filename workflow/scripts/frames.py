"""Rule frames: select sharp, evenly spread frames of a video (issue #4)."""
from hairlib.pipeline import setup_logging
from hairlib.preprocess import select_frames

setup_logging(snakemake.log[0])
select_frames(snakemake.input.video, snakemake.output.frames, num_frames=int(snakemake.params.num_frames))
