"""Report: tables, the paper's figures, the results page, animations and exports of results (xarray Datasets).

Works on Datasets; imports io, core and geometry.  Importing it registers the ``ds.foldframe`` accessor.
"""
from foldframe.report import accessor as _accessor  # noqa: F401  (registers ds.foldframe)
