# Default configuration of `make run`: two synthetic subjects (straight, curly) generated on the fly, each
# with ground truth, scored by the strand metrics. Every key is documented in
# workflow/schemas/config.schema.yaml; a stage's defaults are its typed config's, one per profile
# (hairlib.profiles.STAGES, e.g. hairlib.synth.config, hairlib.metrics.config).
profile: preview        # test | preview | paper
device: auto            # auto | cpu | cuda | cuda:N | mps
subjects:
  - id: synth_straight_medium
    kind: synthetic
    synthetic: {style: straight, length: medium, parting: left, seed: 1}
  - id: synth_curly_short
    kind: synthetic
    synthetic: {style: curly, length: short, parting: none, hair_color: black, seed: 3}
# Real data: point `path` at your own folders, e.g.
#  - id: h3ds_scene
#    kind: h3ds
#    path: /data/h3ds/1b2a8613401e42a8
#  - id: studio
#    kind: multiview
#    path: /data/my_scene        # hairlib scene folder (docs/formats.md)
evaluation:
  baselines: [gt, gt_offset]
  fine_methods: [fine, field_trace, prior_sample]   # Stage II's full method and its two floors; `snakemake ablation` adds the rest
  offset_mm: 2.5
