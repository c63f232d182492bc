"""Exports a user opens: clean strands (trimmed at the bust) and Alembic grooms for Unreal (through bpy)."""
