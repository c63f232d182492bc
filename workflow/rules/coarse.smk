# Stage I (issue #13): hair and bust SDFs with the orientation field, per subject
# (backends grid | mlp | oracle; config key subjects[<id>].coarse, sizes from the profile).
# The output folder also holds masks_refined/{hair,bust,person}/NNN.png + summary.json (issue #15):
# the masks the final meshes render in every view (first hit of each camera ray), with their IoU
# against the input masks (and the truth on synthetic subjects); Stage II reads them with
# subjects[<id>].fine.mask_source: refined. Off with subjects[<id>].coarse.write_refined_masks: false.
rule coarse:
    input:
        scene="results/{subject}/scene",
        masks="results/{subject}/masks",
        orientation="results/{subject}/orientation",
        head="results/{subject}/head",
    output:
        coarse=directory("results/{subject}/coarse"),
    params:
        config=coarse_config,
        code=entry_hash("hairlib.pipeline.coarse:coarse"),
    log:
        "logs/coarse/{subject}.log",
    benchmark:
        "results/benchmarks/coarse/{subject}.tsv"
    threads: rule_threads("coarse")
    resources:
        mem_mb=6000,
        runtime=30,
        gpu=1,
    script:
        "../scripts/coarse.py"
