"""qftrack's tracker: legs fused into person tracks, and the application (pipeline, CLI)."""

__version__ = "0.1.0"
__all__ = ["__version__"]
