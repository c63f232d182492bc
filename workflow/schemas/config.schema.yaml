$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the hairlib workflow. A stage's keys (subjects[].synthetic,
  subjects[].video, subjects[].masks, subjects[].landmarks, head, orientation, prior, evaluation)
  are fields of its typed config (a frozen dataclass, one instance per profile,
  hairlib.profiles.STAGES): their defaults live there and only there, and this schema describes
  them without restating them; the workflow-wide keys (profile, device, seed, mediapipe_venv)
  keep their defaults here.
type: object
additionalProperties: false
properties:
  profile:
    description: >
      Size profile for every stage: 'test' (seconds per stage, for CI), 'preview'
      (minutes per stage on a 2-core CPU), 'paper' (the paper's settings, for a GPU).
    type: string
    enum: [test, preview, paper]
    default: preview
  device:
    description: >
      Torch device for the learning stages: 'auto' (CUDA if available, else CPU), 'cpu',
      'cuda', 'cuda:N' or 'mps'. Nothing in the workflow hard-codes a device.
    type: string
    pattern: "^(auto|cpu|mps|cuda(:[0-9]+)?)$"
    default: auto
  threads:
    description: >
      CPU threads per job of a rule, capped at --cores. The training rules strand_dataset,
      strand_vae, hairstyle_textures, coarse and fine default to 1, so that two of them, or one and
      Stage I, run side by side on a 2-core host; diffusion_prior defaults to every core, as it runs
      after Stage I, alone (measured on two hosts: benchmarks/reports/threads/README.md). The
      per-subject rules orientation, head and evaluate_strands default to half the cores, so that
      they run beside the prior chain. Raise them on a larger machine, e.g. {strand_vae: 8, fine: 4}.
    type: object
    additionalProperties:
      type: integer
      minimum: 1
    propertyNames:
      enum: [strand_dataset, strand_vae, hairstyle_textures, diffusion_prior, coarse, fine, orientation, head,
             evaluate_strands]
    default: {}
  seed:
    description: Global seed added to every per-subject seed that a stage derives.
    type: integer
    minimum: 0
    default: 0
  subjects:
    description: The subjects to process, one entry each.
    type: array
    minItems: 1
    items:
      type: object
      additionalProperties: false
      required: [id, kind]
      properties:
        id:
          description: Unique subject name; used in every output path (letters, digits, '_' and '-').
          type: string
          pattern: "^[A-Za-z0-9][A-Za-z0-9_-]*$"
        kind:
          description: >
            Input type: 'synthetic' (generated on the fly with ground truth), 'multiview'
            (a scene folder in hairlib's format), 'h3ds' (an H3DS scene folder, read as is),
            'video' (a phone video or a folder of frames at 'path', or a synthetic orbit video from
            'synthetic_video'; rules frames and colmap).
          type: string
          enum: [synthetic, multiview, h3ds, video]
        path:
          description: Input folder or file for 'multiview', 'h3ds' and 'video' subjects (absolute, or relative to the working directory).
          type: string
        masks:
          description: >
            How hair and bust masks are obtained for this subject: fields of
            hairlib.preprocess.masks_config.MasksConfig (defaults there, one per profile).
          type: object
          additionalProperties: false
          default: {}
          properties:
            backend:
              description: >
                'auto' (provided for synthetic subjects and multiview folders with masks/hair,
                portrait otherwise), 'provided' (the scene's own masks), 'onnx' (your segmentation
                model, see 'onnx'), 'learned' (hairlib's small network trained on synthetic renders),
                'portrait' (real photos: MediaPipe person segmentation and face mesh in the mediapipe
                venv, plus the learned network's hair refined by a colour model; see 'portrait').
              type: string
              enum: [auto, provided, onnx, learned, portrait]
            onnx:
              description: >
                For 'onnx': keys of hairlib.preprocess.masks.OnnxMaskConfig (model_path, input_size,
                mean, std, channel_order, layout, hair_class_ids, person_class_ids, output).
              type: object
            portrait:
              description: >
                For 'portrait': keys of hairlib.preprocess.masks_portrait.PortraitConfig
                (person_source, min_detection_confidence, timeout_s, refine: keys of
                hairlib.preprocess.portrait_refine.RefineConfig).
              type: object
            post:
              description: >
                Clean-up of every backend's probabilities: keys of
                hairlib.preprocess.mask_common.PostprocessConfig (threshold, max_hole_frac,
                min_island_frac; areas as fractions of the image area).
              type: object
              additionalProperties: false
              properties:
                threshold: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
                max_hole_frac: {type: number, minimum: 0}
                min_island_frac: {type: number, minimum: 0}
            min_views:
              description: Fewest views with usable masks; fewer stop the rule naming the dropped views.
              type: integer
              minimum: 1
        landmarks:
          description: >
            How 2D facial landmarks (68-point iBUG layout) are obtained for this subject: fields of
            hairlib.preprocess.landmarks_config.LandmarksConfig (defaults there, one per profile).
          type: object
          additionalProperties: false
          default: {}
          properties:
            backend:
              description: >
                'auto' (synthetic for synthetic subjects, mediapipe otherwise), 'synthetic'
                (projected ground truth with pixel noise), 'provided' (NNN.txt / NNN.npy files in
                'path'), 'mediapipe' (face mesh mapped to 68 points, in its own venv).
              type: string
              enum: [auto, synthetic, provided, mediapipe]
            path:
              description: Folder of NNN.txt (68 lines 'x y [confidence]') or NNN.npy files, for 'provided'.
              type: string
            noise_px:
              description: Gaussian pixel noise of the 'synthetic' backend, pixels per coordinate.
              type: number
              minimum: 0
            seed:
              description: Noise seed of the 'synthetic' backend; added to the global seed.
              type: integer
              minimum: 0
            min_visible:
              description: "'synthetic': fewest visible points for a view to count as having a face."
              type: integer
              minimum: 1
              maximum: 68
            min_detection_confidence:
              description: "'mediapipe': face-mesh detection threshold."
              type: number
              exclusiveMinimum: 0
              exclusiveMaximum: 1
            timeout_s:
              description: "'mediapipe': limit of the MediaPipe worker (all views together), seconds."
              type: number
              exclusiveMinimum: 0
        synthetic:
          description: Generator settings for 'synthetic' subjects (ignored for other kinds); unset sizes come from the profile.
          type: object
          default: {}
          additionalProperties: false
          properties:
            style:
              description: Hairstyle curl class.
              type: string
              enum: [straight, wavy, curly]
            length:
              description: Hairstyle length class (short about 4-10 cm, medium 12-25 cm, long 28-45 cm).
              type: string
              enum: [short, medium, long]
            parting:
              description: Where the hair parts.
              type: string
              enum: [none, center, left, right]
            num_strands:
              description: Ground-truth strands (1,000 to 50,000); default from the profile.
              type: integer
              minimum: 1000
              maximum: 50000
            num_views:
              description: Rendered views; default from the profile.
              type: integer
              minimum: 2
              maximum: 200
            width:
              description: Image width in pixels (64 to 2048); default from the profile.
              type: integer
              minimum: 64
              maximum: 2048
            height:
              description: Image height in pixels (64 to 2048); default from the profile.
              type: integer
              minimum: 64
              maximum: 2048
            spp:
              description: Samples per pixel of the RGB render; default from the profile.
              type: integer
              minimum: 1
              maximum: 1024
            rig:
              description: Camera layout ('mixed' = ring at head height + elevated ring + top views).
              type: string
              enum: [mixed, ring, elevated, top]
            hair_color:
              description: Hair colour preset of the renderer.
              type: string
              enum: [black, brown, blonde, red]
            shape_std:
              description: Standard deviation of the random head-shape coefficients (0 = template head).
              type: number
              minimum: 0
              maximum: 3
            melanin_jitter:
              description: >
                Per-strand hair colour variation of the renderer, the standard deviation of the log
                melanin multiplier of each strand (0 = one uniform colour; 0.3 = x0.74 to x1.35 at one sigma).
              type: number
              minimum: 0
              maximum: 2
            seed:
              description: Generator seed (hairstyle, head shape, lights); added to the global seed.
              type: integer
              minimum: 0
        coarse:
          description: >
            Stage I (rule coarse, issue #13) overrides for this subject: keys of
            hairlib.coarse.config.CoarseConfig (backend grid | mlp | oracle, iterations, grid_res,
            holdout, refine_cameras, write_refined_masks (coarse/masks_refined/, issue #15), w_*, ...);
            unset keys come from the profile.
          type: object
          default: {}
          properties:
            backend:
              type: string
              enum: [grid, mlp, oracle]
        surface:
          description: >
            Visible-surface (rule visible_surface, issue #13) overrides for this subject: keys of
            hairlib.surface.config.SurfaceConfig (min_views, top_cameras, target_vertices, num_points,
            scalp_distance, ...); unset keys come from the profile.
          type: object
          default: {}
        fine:
          description: >
            Stage II (rule fine, issue #16) overrides for this subject: keys of
            hairlib.fine.config.FineConfig (iterations, strands_per_iter, texture_resolution,
            losses: {vol, chm, orient, silhouette, rgb, prior, w_*, orient_scale: fixed | reliability
            (w_orient scaled by Stage I's L_dir), orient_rho_full}, mask_source: input | refined (the
            render loss's hair masks: rule masks, or Stage I's coarse/masks_refined), ...); sizes default to the profile.
          type: object
        video:
          description: >
            Frame selection and structure from motion of 'video' subjects (rules frames and colmap,
            issue #4; ignored for other kinds). The scene comes out in SfM units; the head fit gives
            the factor to metres (results/{subject}/head/transform.json, key scene_to_metres).
          type: object
          default: {}
          additionalProperties: false
          properties:
            num_frames:
              description: Frames to select (K; the paper uses 60); default from the profile (test 16, preview and paper 60).
              type: integer
              minimum: 8
              maximum: 999
            spread:
              description: >
                'time' (the sharp frames nearest K instants evenly spaced in time) or 'angle' (a first
                COLMAP pass on a subsample, then K equally spaced viewing azimuths, as the paper means).
              type: string
              enum: [time, angle]
            max_height:
              description: Downscale selected frames taller than this (pixels); unset keeps the video's size.
              type: integer
              minimum: 64
            min_sharpness:
              description: A frame is blurred when its variance of the Laplacian is below this fraction of its neighbours' median.
              type: number
              minimum: 0
              exclusiveMaximum: 1
            blur_quantile:
              description: Also drop this lowest fraction of sharpness scores of the video (0 = off).
              type: number
              minimum: 0
              exclusiveMaximum: 1
            rotate:
              description: Extra clockwise rotation (degrees) for videos whose rotation tag the decoder ignores.
              type: integer
              enum: [0, 90, 180, 270]
            matcher:
              description: COLMAP matching, 'sequential' (circular window, loop closure for an orbit) or 'exhaustive' (all pairs, up to ~100 frames).
              type: string
              enum: [sequential, exhaustive]
            camera_model:
              description: Shared COLMAP camera, 'SIMPLE_RADIAL' (undistorted to PINHOLE afterwards) or 'PINHOLE'.
              type: string
              enum: [SIMPLE_RADIAL, PINHOLE]
        synthetic_video:
          description: >
            For a 'video' subject without 'path': render a synthetic orbit video of a synthetic subject
            (rule synthetic_video, hairlib.synth.video) into results/{subject}/source/ and use it as the
            input; it carries ground truth (true cameras, masks, head), so the default backends become
            'provided' masks and 'synthetic' landmarks and the recovered metric scale can be checked.
            Keys and defaults: hairlib.synth.video.OrbitVideoConfig.
          type: object
          additionalProperties: false
          properties:
            num_frames:
              description: Frames in the video.
              type: integer
              minimum: 8
              maximum: 2000
            width:
              description: Frame width, pixels.
              type: integer
              minimum: 64
              maximum: 2048
            height:
              description: Frame height, pixels.
              type: integer
              minimum: 64
              maximum: 2048
            fov_deg:
              description: Horizontal field of view, degrees.
              type: number
            orbit_radius:
              description: Camera distance to the head centre, metres.
              type: number
            elevation_deg:
              description: Camera elevation above the head centre, degrees.
              type: number
            arc_deg:
              description: Azimuth range of the orbit, degrees (360 = closed).
              type: number
            speed_variation:
              description: Hand-held speed variation a in azimuth(s) = arc (s + a sin(2 pi s) / (2 pi)).
              type: number
            blurred:
              description: Frame indices given motion blur (the frames rule must skip them).
              type: array
              items: {type: integer, minimum: 0}
            blur_px:
              description: Motion-blur kernel length, pixels.
              type: integer
              minimum: 3
            num_strands:
              description: Hair strands rendered.
              type: integer
              minimum: 0
            style:
              description: Hairstyle curl class.
              type: string
              enum: [straight, wavy, curly]
            length:
              description: Hairstyle length class.
              type: string
              enum: [short, medium, long]
            spp:
              description: Samples per pixel.
              type: integer
              minimum: 1
            fps:
              description: Frame rate of the mp4.
              type: number
            seed:
              description: Subject, texture and sampler seed; added to the global seed.
              type: integer
              minimum: 0
  head:
    description: >
      The head model fitted to every subject's landmarks (issue #3) or to a given head mesh (issue #13):
      fields of hairlib.head.config.HeadConfig (defaults there, one per profile).
    type: object
    additionalProperties: false
    default: {}
    properties:
      backend:
        description: >
          'landmarks' (fit to the 68 landmarks of every view, rule landmarks) or 'mesh' (fit to the
          triangle mesh or point cloud at head.mesh, in the scene's frame, by Chamfer and normal terms;
          for subjects without a visible face; hairlib.head.fit_mesh).
        type: string
        enum: [landmarks, mesh]
      mesh:
        description: >
          Head mesh or point cloud of the 'mesh' backend (.obj/.ply/.stl/.off, .xyz, .npy (N, 3) or .npz
          key points), scene frame and units; '{subject}' in the path is replaced by the subject id.
        type: string
      model:
        description: >
          'template' (hairlib's procedural bust in FLAME layout, shipped), or the path of a
          FLAME generic_model.pkl or of a head model .npz in hairlib's FLAME layout.
        type: string
      landmark_embedding:
        description: FLAME landmark embedding (.npy/.npz); default landmark_embedding.npy beside the model.
        type: string
      scalp:
        description: Scalp region and UV (.npz with scalp_faces or scalp_vertex_idx, and scalp_uv); default scalp.npz beside the model.
        type: string
      silhouette:
        description: Add the bust-mask silhouette term to the landmark fit (slower; fits neck and shoulders too).
        type: boolean
      num_shape:
        description: Shape components fitted by the landmark fit (absent - all of the model's).
        type: integer
        minimum: 1
      noise_px:
        description: Assumed landmark noise of the landmark fit, pixels (sets the default shape_reg).
        type: number
        exclusiveMinimum: 0
      shape_reg:
        description: Weight lambda of the shape prior lambda ||beta||^2 (absent - noise_px^2 / (2 N)).
        type: number
        minimum: 0
      huber_px:
        description: Delta of the pseudo-Huber reprojection loss, pixels.
        type: number
        exclusiveMinimum: 0
      silhouette_weight:
        description: Weight of the silhouette term (with silhouette).
        type: number
        minimum: 0
      stage_iters:
        description: L-BFGS iterations of stage 1 (similarity) and stage 2 (similarity and shape).
        type: array
        items: {type: integer, minimum: 1}
        minItems: 2
        maxItems: 2
      num_sample_vertices:
        description: Model vertices sampled for the silhouette term.
        type: integer
        minimum: 1
      seed:
        description: Seed of the silhouette samples; added to the global seed.
        type: integer
        minimum: 0
      mesh_fit:
        description: >
          Sizes, weights and seed of the 'mesh' backend: keys of hairlib.head.config.MeshFitSettings
          (target_samples, model_samples, search_samples, search_iters, refine_starts, icp_iters,
          rounds, lbfgs_iters, huber, point_weight, normal_weight, shape_reg, trim, seed).
        type: object
  orientation:
    description: >
      Gabor filter bank and post-processing of the orientation maps: fields of
      hairlib.preprocess.orientation.OrientationConfig (defaults there, the paper's bank, equal in
      every profile; hairlib.preprocess.orientation_config).
    type: object
    additionalProperties: false
    default: {}
    properties:
      num_angles:
        description: Orientation bins A (angles i pi / A).
        type: integer
        minimum: 2
        maximum: 255
      sigma_x:
        description: Gaussian std across the stripes (along the carrier), pixels.
        type: number
        exclusiveMinimum: 0
      sigma_y:
        description: Gaussian std along the stripes (the hair direction), pixels.
        type: number
        exclusiveMinimum: 0
      frequency:
        description: Carrier frequency, cycles per pixel.
        type: number
        exclusiveMinimum: 0
      phase:
        description: Carrier phase offset, radians.
        type: number
      kernel_size:
        description: Odd side of every kernel, pixels.
        type: integer
        minimum: 3
      dog:
        description: Apply the difference of Gaussians before filtering.
        type: boolean
      dog_sigmas:
        description: (fine, coarse) sigmas of the difference of Gaussians, pixels.
        type: array
        items: {type: number, exclusiveMinimum: 0}
        minItems: 2
        maxItems: 2
      confidence_cap:
        description: Upper bound of the confidence 1 / Var^2.
        type: number
        exclusiveMinimum: 0
      min_response:
        description: Pixels whose summed filter response (grey units) is below this carry no signal.
        type: number
        minimum: 0
      method:
        description: "'fft' or 'direct' (per-kernel filtering, slower, for checks)."
        type: string
        enum: [fft, direct]
  prior:
    description: Training data of the shared hair prior (issue #5).
    type: object
    additionalProperties: false
    default: {}
    properties:
      usc_dir:
        description: Folder of USC-HairSalon .data files to train on instead of procedural hairstyles.
        type: string
      usc_scale:
        description: Factor turning USC-HairSalon coordinates into metres in the template head's frame.
        type: number
        exclusiveMinimum: 0
  mediapipe_venv:
    description: >
      Separate virtual environment with mediapipe 0.10.21 for the 'mediapipe' landmark backend
      (it pins numpy < 2, so it cannot share the main one); `make` creates it when a subject uses that backend.
    type: string
    default: .venv-mediapipe
  export:
    description: >
      The strands a user opens (rule export_strands, issue #14): results/{subject}/export/{method}/strands.<fmt>,
      trimmed where they run into the bust (Stage I's bust SDF).
    type: object
    additionalProperties: false
    default: {}
    properties:
      formats:
        description: >
          Files written: hair, ply, obj, usdc, and abc (Alembic curves for Unreal's groom importer, written
          through Blender's bpy in its own venv; `make run` builds it only when abc is asked for).
        type: array
        items: {type: string, enum: [hair, ply, obj, usdc, abc]}
        uniqueItems: true
        default: [hair, ply, usdc]
      trim_tolerance_mm:
        description: Depth inside the bust a strand may reach before it is cut there, millimetres.
        type: number
        minimum: 0
        default: 1.0
      bpy_venv:
        description: The venv with bpy 4.5 (Blender as a Python module) for the abc format.
        type: string
        default: .venv-bpy
  h3ds_eval:
    description: The H3DS protocol of 'h3ds' subjects (rule h3ds_eval; keys of hairlib.metrics.h3ds.H3DSEvalConfig).
    type: object
    additionalProperties: false
    default: {}
    properties:
      scale:
        description: Landmark alignment and ICP fit a similarity, the toolkit's default (false - rigid only).
        type: boolean
      icp_iterations:
        description: ICP iterations (default 20, the toolkit's).
        type: integer
        minimum: 1
      icp_threshold:
        description: ICP stops when the mean error changes by less than this, millimetres.
        type: number
        exclusiveMinimum: 0
      face_region:
        description: Ground-truth region file (regions/<name>.txt) for ICP and the face row.
        type: string
  evaluation:
    description: How strands are scored against ground truth.
    type: object
    additionalProperties: false
    default: {}
    properties:
      baselines:
        description: >
          Reference methods that need no reconstruction, evaluated for every subject with
          ground truth: 'gt' (the ground truth itself, the metric's upper bound) and
          'gt_offset' (the ground truth moved rigidly by offset_mm, a known degradation).
        type: array
        items:
          type: string
          enum: [gt, gt_offset]
        uniqueItems: true
      offset_mm:
        description: Length of the rigid offset of the 'gt_offset' baseline, millimetres.
        type: number
        exclusiveMinimum: 0
      offset_direction:
        description: Direction of the 'gt_offset' move in the subject's frame (normalised).
        type: array
        items: {type: number}
        minItems: 3
        maxItems: 3
      thresholds:
        description: Distance (mm) / angle (degrees) pairs of the precision, recall and F-score table.
        type: array
        minItems: 1
        items:
          type: array
          items: {type: number, exclusiveMinimum: 0}
          minItems: 2
          maxItems: 2
      num_points:
        description: Points per strand after arc-length resampling of both sides.
        type: integer
        minimum: 2
      fine_methods:
        description: >
          Stage II methods (rule fine, issue #16) scored against ground truth beside the baselines:
          any of geom, geom_no_chm, geom_no_vol, geom_no_orient, render_ns, rgb, mask, fine_no_rgb,
          fine_no_prior, fine, prior_sample, field_trace. Empty or absent evaluates none.
        type: array
        items:
          type: string
          enum: [geom, geom_no_chm, geom_no_vol, geom_no_orient, render_ns, rgb, mask, fine_no_rgb,
                 fine_no_prior, fine, prior_sample, field_trace]
        uniqueItems: true
      max_strands:
        description: Strands per side at most (a seeded random subset above it); default from the profile.
        type: integer
        minimum: 1
required: [subjects]
