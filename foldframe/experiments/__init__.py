"""Experiments: specs (TOML + pydantic), sweeps, claims, one run, hypotheses, opening results.
"""
