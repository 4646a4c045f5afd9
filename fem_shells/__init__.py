"""fem_shells: thin elastic shells with frozen disclinations on FEniCSx."""

__version__ = "0.1.0"
