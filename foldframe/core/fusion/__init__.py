"""Fused passes: the element terms of every force, run as one numba loop per element set.

The author's part is the term API (:mod:`foldframe.core.fusion.terms`: :class:`ElementTerm`,
:data:`ELEMENT_SETS`), exported by :mod:`foldframe.plugin`.  The rest is the core's own:

* :mod:`~foldframe.core.fusion.kinds`: per element kind, the code a pass runs around its terms;
* :mod:`~foldframe.core.fusion.generated_module`: a pass's loops, written to the cache and imported;
* :mod:`~foldframe.core.fusion.fused_pass`: :class:`FusedPass`, one pass over one element set;
* :mod:`~foldframe.core.fusion.vertex_blocks`: blocks of elements with disjoint vertices (threads);
* :mod:`~foldframe.core.fusion.passes`: :class:`Fusion`, the passes of a simulation;
* :mod:`~foldframe.core.fusion.standalone`: a force's own ``add_force`` and ``update`` from its terms.
"""
from foldframe.core.fusion.terms import ELEMENT_SETS, ElementSet, ElementTerm

__all__ = ["ELEMENT_SETS", "ElementSet", "ElementTerm"]
