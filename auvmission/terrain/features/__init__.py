"""Bathymetric features: geometric (Horn slope, aspect, TRI) and encoded (autoencoder latents)."""

from .raster import FeatureRaster

__all__ = ["FeatureRaster"]
