"""The study platform: environments, data sets, protocols, the app, simulated participants, the CLI."""
