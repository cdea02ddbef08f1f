"""The per-step numerics of one arm on floats, from one source.

Muscles and arm dynamics (:mod:`.arm`), the plant (:mod:`.plant`), laws, γ update and pressure
split (:mod:`.law`), the sampled-data loop with its reference and encoders (:mod:`.loop`) and the
figures of a whole run (:mod:`.summary`), over the helpers of :mod:`.scalar`.

Cython pure-Python mode: each module is compiled to an extension at install, its ``.pxd`` giving
the others C-level access (docs/native.md), or all run as plain Python where no compiler was at
hand (:data:`COMPILED` tells which). The formulas are those of the numpy reference
(:mod:`pam_model.arm`, :mod:`pam_model.manipulator`, :mod:`pam_controller.sliding_mode`,
:mod:`pam_controller.allocation`, :mod:`pam_sim.plant`), term for term in the same order; tests hold
the two to 1e-12 relative. Per-muscle values run (right, left) per joint (the row-major order of the
numpy (n, 2) arrays), matrices are n·n rows. Buffers are float64 vectors (numpy arrays or
``array('d')``). Units: SI, pressures Pa gauge.
"""
from .arm import FORCE_MODELS, Muscles
from .law import SATURATION_TOL_NM, Law, Split
from .loop import COMPILED, Encoder, Period, flow, record_width, run, sinusoid_sample, sinusoid_table
from .plant import Held, Plant
from .scalar import OutsideGeometry, vector, zeros
from .summary import FIGURES, summarise, summary_width

__all__ = ["COMPILED", "FIGURES", "FORCE_MODELS", "SATURATION_TOL_NM", "Encoder", "Held", "Law", "Muscles",
           "OutsideGeometry", "Period", "Plant", "Split", "flow", "record_width", "run", "sinusoid_sample",
           "sinusoid_table", "summarise", "summary_width", "vector", "zeros"]
