"""Rules report_*: one figure (or table page) of the run report; params.kind picks the entry function."""
from hairlib.pipeline.common import setup_logging
from hairlib.pipeline import report as R

setup_logging(snakemake.log[0])
kind, inp, wc = snakemake.params.kind, snakemake.input, snakemake.wildcards
out = snakemake.output[0]
if kind == "views":
    R.figure_views(inp.scene, out)
elif kind == "masks":
    R.figure_masks(inp.masks, out)
elif kind == "orientation":
    R.figure_orientation(inp.orientation, out)
elif kind == "coarse":
    R.figure_meshes(inp.scene, [f"{inp.coarse}/hair.ply", f"{inp.coarse}/bust.ply"], out)
elif kind == "strands":
    R.figure_strands(inp.scene, inp.strands, out, wc.method)
elif kind == "fine_curves":
    R.figure_curves([(f"{wc.subject} {wc.method}", inp.curves)], out)
elif kind == "prior_curves":
    R.figure_curves([("strand VAE", R.latest_curves(snakemake.params.runs, "vae")),
                     ("diffusion prior", R.latest_curves(snakemake.params.runs, "diffusion"))], out)
elif kind == "fscore":
    R.figure_fscore([inp.csv], out, title=f"results/tables/{wc.table}.csv")
elif kind == "table":
    R.table_html(inp.md, out)
else:
    raise ValueError(f"report_figure.py: unknown kind {kind!r}")
