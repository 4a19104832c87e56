"""Active preference learning baseline (APReL-style): belief, acquisition, queries, simulated users."""
