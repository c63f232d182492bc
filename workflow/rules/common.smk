# Shared helpers: config validation, the subject table, profile sizes, code fingerprints.
import os
from pathlib import Path

from snakemake.utils import validate

from hairlib.metrics.config import BASELINES
from hairlib.profiles import stage_config
from hairlib.provenance import entry_hash
from hairlib.stage_config import config_dict


validate(config, schema="../schemas/config.schema.yaml", set_default=True)

PROFILE = config["profile"]
SUBJECTS = {s["id"]: s for s in config["subjects"]}
if len(SUBJECTS) != len(config["subjects"]):
    ids = [s["id"] for s in config["subjects"]]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    raise ValueError(f"config key 'subjects': duplicate id(s) {dup}")
def check_video_source(sid):
    """Video subjects: a readable video file or a folder of frames at config key subjects[sid].path,
    or (no path) a synthetic orbit video generated from subjects[sid].synthetic_video. Checked when
    the workflow is parsed, so a bad input stops before any job runs (nothing in results/ is touched)."""
    s = SUBJECTS[sid]
    if s.get("synthetic_video") is not None and "path" in s:
        raise ValueError(f"config key 'subjects[{sid}]': give either 'path' (your video) or 'synthetic_video' (generated), not both")
    if "path" not in s:
        if s.get("synthetic_video") is None:
            raise ValueError(f"config key 'subjects[{sid}].path' is required for kind 'video' "
                             f"(a video file or a folder of frames; or give 'synthetic_video' settings)")
        return
    from hairlib.preprocess.frames import check_video_input

    try:
        check_video_input(s["path"])
    except ValueError as e:
        raise ValueError(f"config key 'subjects[{sid}].path': {e}") from None


for _sid, _s in SUBJECTS.items():
    if _s["kind"] != "video" and _s.get("synthetic_video") is not None:
        raise ValueError(f"config key 'subjects[{_sid}].synthetic_video' is only for kind 'video'")
    if _s["kind"] == "synthetic":
        if "path" in _s:
            raise ValueError(f"config key 'subjects[{_sid}].path': synthetic subjects are generated, give 'synthetic' settings instead")
    elif _s["kind"] == "video" and "path" not in _s:
        check_video_source(_sid)
    else:
        if "path" not in _s:
            raise ValueError(f"config key 'subjects[{_sid}].path' is required for kind '{_s['kind']}'")
        if not os.path.exists(_s["path"]):
            raise ValueError(f"config key 'subjects[{_sid}].path': {_s['path']!r} does not exist")
        if _s["kind"] == "video":
            check_video_source(_sid)
SUBJECT_IDS = list(SUBJECTS)


def stage_params(stage, overrides=None, key=None):
    """The typed config of ``stage`` under the config's profile with ``overrides`` (config keys)
    applied, as the plain dict a rule passes as its ``config`` param (hashable by Snakemake, so a
    changed value reruns the rule); the entry function rebuilds the dataclass from it."""
    return config_dict(stage_config(stage, PROFILE, overrides, key))


# the EvaluationConfig's keys; 'fine_methods' (Stage II's, below) is the workflow's own list
EVAL = stage_params("evaluation", {k: v for k, v in config["evaluation"].items() if k != "fine_methods"})


#: threads of the per-subject preprocessing rules by default: half the cores, so that on a 2-core
#: machine they run beside the one-thread prior chain instead of waiting for a gap in it
HALF_CORES = max(1, workflow.cores // 2)
#: threads of diffusion_prior by default: every core, since it starts after Stage I of every
#: subject, alone on the machine (benchmarks/reports/threads/README.md)
ALL_CORES = max(1, workflow.cores)

#: scheduling priorities: the synthetic renders (all cores) first, then the prior chain, the
#: longest path of the DAG (strand_dataset -> strand_vae -> hairstyle_textures -> diffusion_prior -> fine),
#: which carries PRIORITY_PRIOR too
PRIORITY_RENDER = 20
PRIORITY_PRIOR = 10


def rule_threads(rule_name, default=1):
    """``threads`` of a rule: config key threads.<rule_name> (else ``default``), capped at --cores."""
    return max(1, min(int(config.get("threads", {}).get(rule_name, default)), workflow.cores))


def ids_of_kind(*kinds):
    return [sid for sid, s in SUBJECTS.items() if s["kind"] in kinds]


def wildcard_regex(values):
    """A regex matching exactly these wildcard values (never matching when empty)."""
    import re

    return "|".join(re.escape(v) for v in values) if values else "(?!x)x"


def has_ground_truth(sid):
    """Subjects whose scene will carry gt/strands.*: synthetic ones, and multiview folders that ship it."""
    s = SUBJECTS[sid]
    if s["kind"] == "synthetic":
        return True
    if s["kind"] == "multiview":
        gt = Path(s["path"]) / "gt"
        return gt.is_dir() and any(p.stem == "strands" for p in gt.iterdir())
    return False


def synthetic_settings(wildcards):
    """The SyntheticSubjectConfig of a synthetic subject (config key ``rig`` is the field ``layout``;
    its ``seed`` is added to the global seed)."""
    sid = wildcards.subject
    over = dict(SUBJECTS[sid].get("synthetic") or {})
    if "rig" in over:
        over["layout"] = over.pop("rig")
    over["seed"] = int(over.get("seed", 0)) + int(config["seed"])
    return stage_params("synthetic", over, f"subjects[{sid}].synthetic")


def is_synthetic_video(sid):
    """A video subject rendered by rule synthetic_video (it has ground truth and rendered masks)."""
    return SUBJECTS[sid]["kind"] == "video" and SUBJECTS[sid].get("synthetic_video") is not None


def video_source(wildcards):
    """Input of rule frames: the configured video (file or frame folder), or the folder of rule
    synthetic_video (a directory output; the mp4 inside it is :func:`video_file`)."""
    sid = wildcards.subject
    return f"results/{sid}/source" if is_synthetic_video(sid) else SUBJECTS[sid]["path"]


def video_file(wildcards):
    """The video file (or frame folder) that rule frames reads."""
    sid = wildcards.subject
    return f"results/{sid}/source/video.mp4" if is_synthetic_video(sid) else SUBJECTS[sid]["path"]


def colmap_inputs(wildcards):
    inputs = {"frames": f"results/{wildcards.subject}/frames"}
    if is_synthetic_video(wildcards.subject):
        inputs["truth"] = f"results/{wildcards.subject}/source"
    return inputs


def video_settings(sid):
    """The VideoConfig of a video subject (config key subjects[sid].video over the profile's), as a dict."""
    return stage_params("video", SUBJECTS[sid].get("video"), f"subjects[{sid}].video")


def frames_config(sid):
    """What rule frames depends on: the VideoConfig without the COLMAP fields."""
    return {k: v for k, v in video_settings(sid).items() if k not in ("matcher", "camera_model")}


def colmap_options(sid):
    v = video_settings(sid)
    return {"matcher": v["matcher"], "camera_model": v["camera_model"]}


def synthetic_video_settings(wildcards):
    settings = dict(SUBJECTS[wildcards.subject]["synthetic_video"])
    settings["seed"] = int(settings.get("seed", 0)) + int(config["seed"])
    return settings


def landmark_settings(sid):
    """The resolved LandmarksConfig of a subject as a dict: subjects[sid].landmarks over the profile's,
    backend 'auto' resolved by the subject's kind (synthetic for synthetic subjects and synthetic
    videos, mediapipe otherwise), the global seed added to its seed."""
    key = f"subjects[{sid}].landmarks"
    over = dict(SUBJECTS[sid].get("landmarks") or {})
    cfg = stage_config("landmarks", PROFILE, over, key)
    backend = cfg.backend
    if backend == "auto":
        backend = "synthetic" if SUBJECTS[sid]["kind"] == "synthetic" or is_synthetic_video(sid) else "mediapipe"
    if backend == "provided" and not cfg.path:
        raise ValueError(f"config key '{key}.path' is required for backend 'provided'")
    over.update(backend=backend, seed=int(cfg.seed) + int(config["seed"]))
    return stage_params("landmarks", over, key)


def landmark_backend(sid):
    return landmark_settings(sid)["backend"]


def mask_settings(sid):
    """The resolved MasksConfig of a subject as a dict: subjects[sid].masks over the profile's,
    backend 'auto' resolved: provided for synthetic subjects, synthetic videos (their rendered
    masks travel into the scene) and multiview folders with masks/hair, portrait otherwise (real
    photos: video, H3DS, multiview without hair masks; issue #15)."""
    key = f"subjects[{sid}].masks"
    over = dict(SUBJECTS[sid].get("masks") or {})
    cfg = stage_config("masks", PROFILE, over, key)
    backend = cfg.backend
    if backend == "auto":
        s = SUBJECTS[sid]
        if is_synthetic_video(sid) or s["kind"] == "synthetic" or (
                s["kind"] == "multiview" and (Path(s["path"]) / "masks" / "hair").is_dir()):
            backend = "provided"
        else:
            backend = "portrait"
    if backend == "onnx" and not (cfg.onnx and "model_path" in cfg.onnx):
        raise ValueError(f"config key '{key}.onnx' (with model_path) is required for backend 'onnx'")
    over["backend"] = backend
    return stage_params("masks", over, key)


def mask_backend(sid):
    return mask_settings(sid)["backend"]


def mask_inputs(wildcards):
    inputs = {"scene": f"results/{wildcards.subject}/scene"}
    if mask_backend(wildcards.subject) in ("learned", "portrait"):
        inputs["segnet"] = "results/models/segnet.pt"
    return inputs


def mediapipe_venv(uses):
    """The MediaPipe venv (config key mediapipe_venv) for a job whose backend runs MediaPipe, else
    None (so a changed venv path reruns only those jobs)."""
    return config["mediapipe_venv"] if uses else None


def head_settings(sid):
    """The resolved HeadConfig for a subject as a dict: config key head over the profile's, '{subject}'
    in head.mesh replaced by the subject id, the global seed added to its seed."""
    over = dict(config.get("head") or {})
    cfg = stage_config("head", PROFILE, over, "head")
    if cfg.backend == "mesh" and not cfg.mesh:
        raise ValueError("config key 'head.mesh': required with head.backend 'mesh'")
    if cfg.mesh:
        over["mesh"] = cfg.mesh.replace("{subject}", sid)
    over["seed"] = int(cfg.seed) + int(config["seed"])
    return stage_params("head", over, "head")


def head_inputs(wildcards):
    """Inputs of rule head: the landmarks for head.backend 'landmarks', the head mesh (config key
    head.mesh, '{subject}' replaced) for 'mesh' (issue #13)."""
    inputs = {"scene": f"results/{wildcards.subject}/scene", "masks": f"results/{wildcards.subject}/masks"}
    cfg = head_settings(wildcards.subject)
    if cfg["backend"] == "mesh":
        inputs["mesh"] = cfg["mesh"]
    else:
        inputs["landmarks"] = f"results/{wildcards.subject}/landmarks"
    return inputs


def surface_config(wildcards):
    """The resolved SurfaceConfig of a subject as a plain dict (profile, then subjects[<id>].surface)."""
    sid = wildcards.subject
    return stage_params("surface", dict(SUBJECTS[sid].get("surface") or {}), f"subjects[{sid}].surface")


# synthetic subjects carry every ground truth Stage I's figures need (strands, bust, depth maps, masks)
COARSE_EVAL_SUBJECTS = [sid for sid in SUBJECT_IDS if SUBJECTS[sid]["kind"] == "synthetic"]


def evaluation_settings():
    """The metric part of the EvaluationConfig (StrandMetricConfig's fields): what rule
    evaluate_strands depends on (a changed baseline offset does not rerun the metrics)."""
    return {k: EVAL[k] for k in ("num_points", "thresholds", "max_strands", "seed")}


def predicted_strands(wildcards):
    if wildcards.method in BASELINES:
        return f"results/{wildcards.subject}/baselines/{wildcards.method}/strands.hair"
    return f"results/{wildcards.subject}/fine/{wildcards.method}/strands.hair"


EVAL_METHODS = list(EVAL["baselines"]) + list(config["evaluation"].get("fine_methods", []))  # Stage II methods behind the switch
EVAL_SUBJECTS = [sid for sid in SUBJECT_IDS if has_ground_truth(sid)]
TABLE_OUTPUTS = (
    expand("results/tables/strands.{ext}", ext=["csv", "md", "tex"]) if EVAL_SUBJECTS and EVAL_METHODS else []
)


# ---------------------------------------------------------------- stage helpers
# Functions of the stage rule files, kept here so that each rule file holds rules only (snakemake --lint).
# They are called when a later rule file is parsed or a job is planned, so the globals they read
# (FINE_METHODS from fine.smk, TABLE_OUTPUTS from evaluate.smk, REPORT_DIR, H3DS_OUTPUTS from report.smk)
# exist by then.


def coarse_config(wildcards):
    """The resolved Stage I config of a subject as a plain dict (the profile's CoarseConfig, the
    global device, camera refinement on for video subjects (SfM poses), then the overrides of
    config key subjects[<id>].coarse)."""
    sid = wildcards.subject
    overrides = {"device": config["device"], "refine_cameras": SUBJECTS[sid]["kind"] == "video",
                 **dict(SUBJECTS[sid].get("coarse") or {})}
    return stage_params("coarse", overrides, f"subjects[{sid}].coarse")


def fine_overrides(wildcards):
    """Config key subjects[<id>].fine: FineConfig overrides for this subject (sizes from the profile);
    mask_source: refined makes the render loss read coarse/masks_refined/hair/ instead of masks/hair/."""
    return dict(SUBJECTS[wildcards.subject].get("fine") or {})


def has_rule(name):
    """Whether a rule of this name is defined (by a rule file included before this one)."""
    return any(r.name == name for r in workflow.rules)


def runtime_inputs(wildcards):
    """The metric tables, the last jobs of a run, so the runtime table is written after the jobs it times
    (the strand table gathers every evaluated method once the stages' methods join EVAL_METHODS)."""
    return list(TABLE_OUTPUTS) + list(H3DS_OUTPUTS)


def report_items(subjects=None, prior=True):
    """The report's items for these subjects (default all): figures of every stage that has a rule."""
    subjects = SUBJECT_IDS if subjects is None else list(subjects)
    items = []
    for sid in subjects:
        items.append(f"{REPORT_DIR}/{sid}/views.png")
        if has_rule("masks"):
            items.append(f"{REPORT_DIR}/{sid}/masks.png")
        if has_rule("orientation"):
            items.append(f"{REPORT_DIR}/{sid}/orientation.png")
        if has_rule("coarse"):
            items.append(f"{REPORT_DIR}/{sid}/coarse.png")
        methods = list(EVAL_METHODS) if sid in EVAL_SUBJECTS else []
        if has_rule("fine"):  # the full method; the ablation's variants are in its table
            methods += [m for m in REPORT_FINE_METHODS if m not in methods]
            items += [f"{REPORT_DIR}/{sid}/curves_{m}.png" for m in REPORT_FINE_METHODS]
        items += [f"{REPORT_DIR}/{sid}/strands_{m}.png" for m in methods]
    if prior and has_rule("diffusion_prior"):
        items.append(f"{REPORT_DIR}/prior_curves.png")
    tables = ["strands"] if TABLE_OUTPUTS else []
    tables += ["coarse"] if has_rule("coarse_table") and COARSE_EVAL_SUBJECTS else []
    # the ablation's table only when the run evaluates every Stage II method (the `ablation` target)
    tables += ["ablation"] if has_rule("ablation") and set(FINE_METHODS) <= set(EVAL_METHODS) else []
    tables += ["h3ds"] if H3DS_OUTPUTS else []
    items += [f"{REPORT_DIR}/tables/{t}.html" for t in tables]
    items += [f"{REPORT_DIR}/fscore_{t}.png" for t in tables if t in ("strands", "ablation")]
    return items
