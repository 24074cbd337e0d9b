"""foldframe's standard plugins: forces and constraints of Nie et al. 2010 and a few more.

Each module is one entry point of the ``foldframe`` group (see ``pyproject.toml``).
"""
