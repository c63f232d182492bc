"""Rule colmap: structure from motion on the selected frames, the normalised scene (issue #4)."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.scene import video_scene

setup_logging(snakemake.log[0])
video_scene(snakemake.input.frames, snakemake.output.scene, work_dir=snakemake.params.work_dir,
            options=dict(snakemake.params.options), truth_dir=snakemake.input.get("truth"), threads=snakemake.threads)
