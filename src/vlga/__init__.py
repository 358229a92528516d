"""VLGA: a Vision-Language-Geometry-Action driving policy built as a Mixture-of-Transformers."""

__version__ = "0.1.0"
