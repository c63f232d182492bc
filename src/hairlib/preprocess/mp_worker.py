"""Stand-alone MediaPipe face-mesh worker (runs in its OWN venv, not in hairlib's).

mediapipe 0.10.21 (the last release with bundled models) pins numpy < 2 and ships its own
OpenCV, so it cannot share hairlib's environment; hairlib calls this file as a script with
the other venv's interpreter (``hairlib.preprocess.landmarks.detect_mediapipe``). It imports
only json, sys, numpy, cv2 and mediapipe.

Usage::

    <venv>/bin/python mp_worker.py REQUEST.json RESPONSE.json

REQUEST: ``{"images": [path, ...], "min_detection_confidence": 0.5, "refine_landmarks": true}``.
RESPONSE: ``{"mediapipe": version, "views": [{"image": path, "has_face": bool,
"points": [[u, v, z], ...] (478 with refine_landmarks, else 468) or null, "error": str|null}]}``
with (u, v) in pixels, pixel centres at integers (MediaPipe's normalised x * W - 0.5), and
z MediaPipe's relative depth scaled by W. A view whose image cannot be read gets ``error``.

Portrait mode (the ``portrait`` mask backend, ``hairlib.preprocess.masks_portrait``): REQUEST
adds ``"mode": "portrait"`` and ``"mask_dir": folder``. Per image it runs the face mesh as
above, the selfie segmentation (``model_selection`` 0, the general 256 x 256 model) and the
pose model with its segmentation output (``model_complexity`` 1, bundled), and writes the
person probabilities as 8-bit PNGs (255 = 1.0) ``<mask_dir>/NNNN_selfie.png`` and
``NNNN_pose.png`` (NNNN = the image's index in the request). Each view record adds
``"selfie": png``, ``"pose_seg": png or null`` (null when no pose is found) and
``"pose": [[u, v, visibility], ...]`` (33 BlazePose points, pixels) or null; the response adds
``"contours"``: the face mesh's edge lists (``face_oval``, ``left_eye``, ``right_eye``,
``lips``, ``left_eyebrow``, ``right_eyebrow``), pairs of mesh point indices.
"""

import json
import sys


def main(argv) -> int:
    if len(argv) != 3:
        sys.stderr.write("usage: mp_worker.py REQUEST.json RESPONSE.json\n")
        return 2
    import cv2
    import mediapipe as mp

    with open(argv[1], encoding="utf-8") as fh:
        req = json.load(fh)
    if req.get("mode", "landmarks") == "portrait":
        return portrait(req, argv[2])
    views = []
    with mp.solutions.face_mesh.FaceMesh(
        static_image_mode=True, max_num_faces=1, refine_landmarks=bool(req.get("refine_landmarks", True)),
        min_detection_confidence=float(req.get("min_detection_confidence", 0.5)),
    ) as mesh:
        for path in req["images"]:
            bgr = cv2.imread(path, cv2.IMREAD_COLOR)
            if bgr is None:
                views.append({"image": path, "has_face": False, "points": None, "error": "cannot read image"})
                continue
            h, w = bgr.shape[:2]
            res = mesh.process(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            faces = res.multi_face_landmarks or []
            if not faces:
                views.append({"image": path, "has_face": False, "points": None, "error": None})
                continue
            pts = [[p.x * w - 0.5, p.y * h - 0.5, p.z * w] for p in faces[0].landmark]
            views.append({"image": path, "has_face": True, "points": pts, "error": None})
    with open(argv[2], "w", encoding="utf-8") as fh:
        json.dump({"mediapipe": mp.__version__, "views": views}, fh)
    return 0


def portrait(req: dict, response_path: str) -> int:
    """Portrait mode: face mesh, selfie segmentation and pose (+ its segmentation) per image."""
    import os

    import cv2
    import mediapipe as mp
    import numpy as np

    fm = mp.solutions.face_mesh
    mask_dir = req["mask_dir"]
    os.makedirs(mask_dir, exist_ok=True)
    views = []
    with fm.FaceMesh(static_image_mode=True, max_num_faces=1, refine_landmarks=True,
                     min_detection_confidence=float(req.get("min_detection_confidence", 0.5))) as mesh, \
            mp.solutions.selfie_segmentation.SelfieSegmentation(model_selection=int(req.get("selfie_model", 0))) as selfie, \
            mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1, enable_segmentation=True,
                                   min_detection_confidence=0.5) as pose:
        for k, path in enumerate(req["images"]):
            rec = {"image": path, "has_face": False, "points": None, "selfie": None, "pose_seg": None, "pose": None,
                   "error": None}
            bgr = cv2.imread(path, cv2.IMREAD_COLOR)
            if bgr is None:
                rec["error"] = "cannot read image"
                views.append(rec)
                continue
            h, w = bgr.shape[:2]
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            faces = mesh.process(rgb).multi_face_landmarks or []
            if faces:
                rec["has_face"] = True
                rec["points"] = [[p.x * w - 0.5, p.y * h - 0.5, p.z * w] for p in faces[0].landmark]
            seg = selfie.process(rgb).segmentation_mask
            out = os.path.join(mask_dir, f"{k:04d}_selfie.png")
            cv2.imwrite(out, np.clip(np.asarray(seg, np.float32) * 255.0 + 0.5, 0, 255).astype(np.uint8))
            rec["selfie"] = out
            res = pose.process(rgb)
            if res.pose_landmarks is not None:
                rec["pose"] = [[p.x * w - 0.5, p.y * h - 0.5, p.visibility] for p in res.pose_landmarks.landmark]
            if res.segmentation_mask is not None:
                out = os.path.join(mask_dir, f"{k:04d}_pose.png")
                cv2.imwrite(out, np.clip(np.asarray(res.segmentation_mask, np.float32) * 255.0 + 0.5, 0, 255).astype(np.uint8))
                rec["pose_seg"] = out
            views.append(rec)
    contours = {name: sorted([int(a), int(b)] for a, b in getattr(fm, "FACEMESH_" + name.upper()))
                for name in ("face_oval", "left_eye", "right_eye", "lips", "left_eyebrow", "right_eyebrow")}
    with open(response_path, "w", encoding="utf-8") as fh:
        json.dump({"mediapipe": mp.__version__, "views": views, "contours": contours}, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
