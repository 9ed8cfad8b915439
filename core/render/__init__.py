"""Rendering (paper Sect. 2.3): cameras and the ray marcher, adaptive pixels, and the
medium and image of one frame (``frame``)."""
