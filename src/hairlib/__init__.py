"""hairlib: strand-based hair reconstruction after Neural Haircut (Sklyarova et al., ICCV 2023).

Every computation of the Snakemake workflow lives here; ``workflow/scripts`` only unpack
Snakemake's inputs and call one function of this package.

Conventions used throughout:
  * units are metres; metric thresholds are quoted in millimetres;
  * cameras are OpenCV convention: x right, y down, z forward, ``x_cam = R @ X + t``,
    pixel ``u ~ K @ x_cam`` with pixel centres at integer coordinates;
  * strands are polylines rooted on the scalp: point 0 is the root.
"""

__version__ = "0.1.0"
