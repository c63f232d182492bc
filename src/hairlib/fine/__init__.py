"""Stage II, strand fitting (paper Sec. 3.4): a latent scalp texture predicted by a U-Net, decoded by
the frozen strand VAE into strands placed on the fitted scalp, fitted with geometric, rendering and
diffusion-prior losses.

Files by role: config (FineConfig, PROFILES, METHODS), texture (U-Net, positional encoding), decode
(roots, differentiable decode + placement), losses (L_vol, L_chm, L_orient, L_prior), render_loss
(L_render through hairlib.render), trainer (the loop, checkpoints, NaN guard), export (final strands),
baselines (prior_sample, field_trace). The rule's entry function is hairlib.pipeline.fine:fine.
"""
