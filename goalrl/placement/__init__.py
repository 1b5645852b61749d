"""goalrl.placement."""
