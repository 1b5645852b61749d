"""goalrl.core."""
