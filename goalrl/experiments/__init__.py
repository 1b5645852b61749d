"""goalrl.experiments."""
