"""Visible hair surface S from the hair and bust SDFs: marching cubes, visibility from the
training and top cameras, automatic remesh, point samples, scalp cut (supplement, "Visible
surface extraction"). Files by role: config, isosurface, visibility, remesh, scalp, extract;
the rule's entry is :func:`hairlib.pipeline.surface.visible_surface`."""

from __future__ import annotations
