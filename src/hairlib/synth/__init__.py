"""Synthetic subjects: procedural hairstyles on the template bust, collisions, camera rigs."""
