"""goalrl.towers."""
