"""Rule export_strands: the strands a user opens, trimmed at the bust, in the configured formats."""
from pathlib import Path

from hairlib.pipeline.common import setup_logging
from hairlib.pipeline.export import export_strands

setup_logging(snakemake.log[0])
scalp_uv = Path(snakemake.input.head) / "scalp_uv.npz"
export_strands(snakemake.input.strands, snakemake.output.export, list(snakemake.params.formats),
               bust_sdf=f"{snakemake.input.coarse}/bust_sdf.npz", tolerance_mm=float(snakemake.params.tolerance_mm),
               scalp_uv=scalp_uv if scalp_uv.is_file() else None, bpy_venv=snakemake.params.bpy_venv)
