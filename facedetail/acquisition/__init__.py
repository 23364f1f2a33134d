"""Thesis Chapter 3, acquiring details: markers (3.1), normals by shape from shading (3.2), normal
difference maps (3.3), the adaptive filter (3.4), and the reconstruction that runs them on a
capture.
"""
