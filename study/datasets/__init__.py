"""Demonstration data sets built from the environments."""
