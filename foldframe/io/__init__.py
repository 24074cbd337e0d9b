"""Input and output: surface and scene files, the embedded scenes, the zarr run store.

Imports the core and geometry layers, never the experiments above.
"""
