"""Rule visible_surface: the visible hair surface S of one subject from its Stage I grids."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.surface import visible_surface

setup_logging(snakemake.log[0])
visible_surface(snakemake.input.coarse, snakemake.input.scene, snakemake.input.head, snakemake.output.surface,
                dict(snakemake.params.config))
