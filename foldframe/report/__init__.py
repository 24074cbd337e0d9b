"""Report: tables, the paper's figures and exports of results (xarray Datasets).

Works on Datasets; imports io, core and geometry.
"""
