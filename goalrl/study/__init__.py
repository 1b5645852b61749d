"""goalrl.study."""
