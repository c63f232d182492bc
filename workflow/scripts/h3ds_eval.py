"""Rule h3ds_eval: the H3DS protocol (h3ds toolkit) on one subject's predicted hair + bust surfaces."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.h3ds import h3ds_eval

setup_logging(snakemake.log[0])
h3ds_eval(snakemake.input.source, [f"{snakemake.input.coarse}/hair.ply", f"{snakemake.input.coarse}/bust.ply"], snakemake.input.head,
          snakemake.wildcards.subject, "coarse", snakemake.output.csv, dict(snakemake.params.settings),
          head_model=snakemake.params.head_model)
