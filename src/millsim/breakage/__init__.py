"""Ore breakage: the population-balance replacement model (docs/model.md §6).

``spec`` holds the ``[materials.breakage]`` keys (pure Python, read by the scenario
validator); ``laws`` the probability of breakage and the draws of the fragments;
``replace`` the replacement of a parent by its daughters during a run.
"""
