"""The package version: one place, read by the package, the build and the provenance."""

__version__ = "0.1.0"
