"""Geometry: triangles, spatial grids, intersections, measures, voxel masks.

Pure functions and numba kernels over plain arrays; imports nothing else of foldframe
but :mod:`foldframe.errors`.
"""
