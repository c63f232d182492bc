# Inputs to the normalised scene folder results/{subject}/scene (docs/formats.md).


rule synthetic_subject:
    output:
        scene=directory("results/{subject}/scene"),
    params:
        settings=synthetic_settings,
        code=code_hash("synth", "head", "io"),
    log:
        "logs/synthetic_subject/{subject}.log",
    benchmark:
        "benchmarks/synthetic_subject/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("synthetic")),
    threads: workflow.cores
    resources:
        mem_mb=4000,
    script:
        "../scripts/synthetic_subject.py"


rule import_scene:
    input:
        source=lambda wc: SUBJECTS[wc.subject]["path"],
    output:
        scene=directory("results/{subject}/scene"),
    params:
        kind=lambda wc: SUBJECTS[wc.subject]["kind"],
        code=code_hash("io"),
    log:
        "logs/import_scene/{subject}.log",
    benchmark:
        "benchmarks/import_scene/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("multiview", "h3ds")),
    threads: 1
    resources:
        mem_mb=2000,
    script:
        "../scripts/import_scene.py"


rule frames:
    input:
        video=lambda wc: SUBJECTS[wc.subject]["path"],
    output:
        frames=directory("results/{subject}/frames"),
    params:
        num_frames=resolve_profile(PROFILE, "video", {})["num_frames"],
        code=code_hash("preprocess"),
    log:
        "logs/frames/{subject}.log",
    benchmark:
        "benchmarks/frames/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("video")),
    threads: 1
    resources:
        mem_mb=4000,
    script:
        "../scripts/frames.py"


rule colmap:
    input:
        frames="results/{subject}/frames",
    output:
        scene=directory("results/{subject}/scene"),
    params:
        code=code_hash("preprocess", "io"),
    log:
        "logs/colmap/{subject}.log",
    benchmark:
        "benchmarks/colmap/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("video")),
    threads: workflow.cores
    resources:
        mem_mb=8000,
    script:
        "../scripts/colmap.py"
