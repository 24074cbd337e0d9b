"""Studies: the benchmarks and numerical studies behind `foldframe bench` and the docs.

By role: :mod:`~foldframe.studies.simulations` builds every study's runs; :mod:`~.yardstick` is the
hand-written minimal step, :mod:`~.kernel_steps` the framework's own kernels stepped bare (the
references), :mod:`~.timing` how steps are timed, :mod:`~.memory_floor` the memory-traffic floor;
one module per study: :mod:`~.speed_table` (the default table), :mod:`~.whole_run` (``--run``),
:mod:`~.idle_components`, :mod:`~.self_intersection_scaling` and :mod:`~.near_list_run` (the three
of ``--scope``, :mod:`~.scope`), :mod:`~.precision` and :mod:`~.reference_error` (``--precision``),
:mod:`~.mesh_convergence` (``--mesh``), :mod:`~.stability_map` (``--stability``).
"""
