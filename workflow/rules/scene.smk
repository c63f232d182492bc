# Inputs to the normalised scene folder results/{subject}/scene (docs/formats.md).


rule synthetic_subject:
    output:
        scene=directory("results/{subject}/scene"),
    params:
        settings=synthetic_settings,
        code=entry_hash("hairlib.pipeline.scene:synthetic_subject"),
    log:
        "logs/synthetic_subject/{subject}.log",
    benchmark:
        "results/benchmarks/synthetic_subject/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("synthetic")),
    priority: PRIORITY_RENDER
    threads: workflow.cores
    resources:
        mem_mb=4000,
        runtime=60,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/synthetic_subject.py"


rule import_scene:
    input:
        source=lambda wc: SUBJECTS[wc.subject]["path"],
    output:
        scene=directory("results/{subject}/scene"),
    params:
        kind=lambda wc: SUBJECTS[wc.subject]["kind"],
        code=entry_hash("hairlib.pipeline.scene:import_scene"),
    log:
        "logs/import_scene/{subject}.log",
    benchmark:
        "results/benchmarks/import_scene/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("multiview", "h3ds")),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/import_scene.py"


rule synthetic_video:
    output:
        source=directory("results/{subject}/source"),
    params:
        settings=synthetic_video_settings,
        code=entry_hash("hairlib.pipeline.scene:synthetic_video"),
    log:
        "logs/synthetic_video/{subject}.log",
    benchmark:
        "results/benchmarks/synthetic_video/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex([sid for sid in ids_of_kind("video") if is_synthetic_video(sid)]),
    threads: workflow.cores
    resources:
        mem_mb=4000,
        runtime=60,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/synthetic_video.py"


rule frames:
    input:
        video=video_source,
    output:
        frames=directory("results/{subject}/frames"),
    params:
        video=video_file,
        config=lambda wc: frames_config(wc.subject),
        code=entry_hash("hairlib.pipeline.scene:video_frames"),
    log:
        "logs/frames/{subject}.log",
    benchmark:
        "results/benchmarks/frames/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("video")),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/frames.py"


rule colmap:
    input:
        unpack(colmap_inputs),
    output:
        scene=directory("results/{subject}/scene"),
    params:
        options=lambda wc: colmap_options(wc.subject),
        work_dir=lambda wc: f"results/{wc.subject}/colmap",
        code=entry_hash("hairlib.pipeline.scene:video_scene"),
    log:
        "logs/colmap/{subject}.log",
    benchmark:
        "results/benchmarks/colmap/{subject}.tsv"
    wildcard_constraints:
        subject=wildcard_regex(ids_of_kind("video")),
    threads: workflow.cores
    resources:
        mem_mb=8000,
        runtime=120,  # minutes, the time limit asked of a cluster
    script:
        "../scripts/colmap.py"
