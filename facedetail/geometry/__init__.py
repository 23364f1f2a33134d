"""Cameras, rasterisation, a mesh seen by a camera, tangent-space normal maps, lengths and unit
vectors: the geometry both chapters use.
"""
