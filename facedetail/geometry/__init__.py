"""Cameras, rasterisation, a mesh seen by a camera, tangent-space normal maps: the geometry both
chapters use.
"""
