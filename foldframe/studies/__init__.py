"""Studies: the benchmarks and numerical studies behind `foldframe bench` (speed, error
against dt and the mesh, stability of hard cases).
"""
