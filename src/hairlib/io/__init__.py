"""Readers and writers: scenes, cameras, images, meshes, strand files."""
