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


if __name__ == "__main__":
    sys.exit(main(sys.argv))
