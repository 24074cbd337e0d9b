"""Core: the mesh (`Surface`), the state, the plugin contract, the registry, the integrator
contract, explicit Newmark, the stability bound, the health checks and the `Simulation`.

Imports only :mod:`foldframe.geometry` and :mod:`foldframe.errors`.
"""
