"""Rule import_scene: validate a multiview scene folder or convert an H3DS one."""
from hairlib.pipeline.scene import import_scene
from hairlib.pipeline.common import setup_logging

setup_logging(snakemake.log[0])
import_scene(snakemake.input.source, snakemake.params.kind, snakemake.output.scene)
