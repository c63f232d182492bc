# Stage I ceiling: the GT oracle (f_hair = distance to the GT strands minus a radius, f_bust from the GT bust,
# beta from the GT tangents) scored by coarse_metrics exactly as the grid backend's Stage I is.
profile: preview
device: auto
subjects:
  - id: synth_straight_medium
    kind: synthetic
    synthetic: {style: straight, length: medium, parting: left, seed: 1}
    coarse: {backend: oracle, bust_extent: domain}
  - id: synth_curly_short
    kind: synthetic
    synthetic: {style: curly, length: short, parting: none, hair_color: black, seed: 3}
    coarse: {backend: oracle, bust_extent: domain}
evaluation:
  baselines: [gt, gt_offset]
  fine_methods: [fine, field_trace, prior_sample]
  offset_mm: 2.5
