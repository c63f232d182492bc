"""Per-view preprocessing: masks, Gabor orientation maps, landmarks (issue #3); video frames and COLMAP (issue #4).

Import the modules themselves (``hairlib.preprocess.orientation`` ...): this package imports
nothing, so each rule's code fingerprint (:func:`hairlib.provenance.entry_hash`) covers only the
modules its entry function uses.
"""
