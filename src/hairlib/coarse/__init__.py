"""Stage I, coarse volumetric reconstruction: hair SDF, bust SDF, colour and orientation fields
(paper Sec. 3.3; issue #13).

config (CoarseConfig, profiles), data (inputs in the unit frame), fields_base / fields_grid /
fields_mlp (the two backends), sampler (visual hull, hierarchical sampling, sphere tracing),
renderer (NeuS with two SDFs), losses, refine (camera corrections), trainer, export (grids,
meshes, renders); grids (the output contract); oracle (ground-truth SDFs) and evaluate (metrics)
are written by their own engineers. The rule's entry function is hairlib.pipeline.coarse:coarse.
"""
