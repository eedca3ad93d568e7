"""vagn: visually adaptive geometric navigation."""

__version__ = "0.1.0"
