"""Relighting under unseen lights: the renderer's whole-result bench and the per-pixel shading of
the detail-only score.
"""
