"""goalrl: learning manipulation under physics constraints with visual perception."""

__version__ = "0.1.0"
