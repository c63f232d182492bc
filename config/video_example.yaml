# A video subject end to end, out of the box: rule synthetic_video renders a synthetic orbit
# "phone video" (hairlib.synth.video: textured bust and backdrop, 4 motion-blurred frames,
# varying orbit speed) with ground truth, then frames -> colmap -> masks -> landmarks -> head.
#
#   .venv/bin/snakemake --cores 2 results/synth_video/head results/synth_video/masks \
#       --configfile config/video_example.yaml
#
# (targets go before --configfile: it takes every word after it as a config file)
#
# (the default target `all` also trains the hair prior: minutes more). Outputs: the scene in SfM
# units (results/synth_video/scene, scene.json "scene_units": "sfm"), and the factor to metres in
# results/synth_video/head/transform.json ("scene_to_metres"), to compare with the true factor in
# results/synth_video/scene/scene.json "ground_truth" -> "sfm_to_metres".
#
# Backends: the defaults for a real video are learned masks and MediaPipe landmarks, which need
# the segnet rule and the MediaPipe venv. This synthetic video carries its rendered hair / person
# masks and its true head, so 'auto' picks 'provided' masks (the rendered ones, carried into the
# scene for the registered frames) and 'synthetic' landmarks (the true 3D landmarks mapped into
# the SfM frame by the Sim(3) from the SfM to the true cameras, projected through the SfM
# cameras with 2 px noise). They are written out below for clarity.
# For your own video: `- {id: phone, kind: video, path: /data/phone.mp4}` with
# masks: {backend: onnx, onnx: {...}} (or learned) and landmarks: {backend: mediapipe}.
profile: test
device: cpu
subjects:
  - id: synth_video
    kind: video
    synthetic_video: {num_frames: 36, width: 320, height: 240, num_strands: 1500, blurred: [5, 12, 20, 29], seed: 0}
    video: {num_frames: 24, matcher: sequential}
    masks: {backend: provided}
    landmarks: {backend: synthetic, noise_px: 2.0}
evaluation:
  baselines: [gt, gt_offset]
