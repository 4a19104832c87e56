"""Baselines PECAN is compared against: SeGMA and Joint VAE."""
