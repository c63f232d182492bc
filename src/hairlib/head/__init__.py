"""Head/bust models in FLAME's layout: the procedural template and model I/O."""

from hairlib.head.model import HeadModel, load_head_model
from hairlib.head.template import build_template_head, template_head

__all__ = ["HeadModel", "build_template_head", "load_head_model", "template_head"]
