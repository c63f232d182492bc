"""The ``learned`` mask backend: our synthetic-trained U-Net (:mod:`hairlib.preprocess.segnet`).

Its own module so that :mod:`hairlib.preprocess.masks` and :mod:`hairlib.preprocess.masks_portrait`
(which uses the network's hair probability) both import it without importing each other.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


class LearnedBackend:
    """Our synthetic-trained U-Net (``segnet.pt`` from :func:`hairlib.preprocess.segnet.train_segnet`)."""

    name = "learned"

    def __init__(self, model_path: str | Path, device: str = "cpu") -> None:
        from hairlib.device import resolve_device
        from hairlib.preprocess.segnet import load_segnet

        self.device = resolve_device(device)
        self.model, self.input_size = load_segnet(model_path, self.device)

    def predict(self, image: np.ndarray, view: str) -> tuple[np.ndarray, np.ndarray]:
        """(hair, person) probabilities at the image's size."""
        from hairlib.preprocess.segnet import predict_probs

        p = predict_probs(self.model, image, self.input_size, self.device)
        return p[2], p[1] + p[2]
