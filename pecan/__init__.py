"""PECAN: a learned canonical space of styles shared across tasks, its ablations and baselines.

Arrays in, arrays out: nothing here knows about simulators, the app or the database.
"""
