"""goalrl.robot."""
