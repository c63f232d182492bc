"""One module per strand file format; ``hairlib.io.strands`` is the dispatching front."""

from ._common import StrandFormatError

__all__ = ["StrandFormatError"]
