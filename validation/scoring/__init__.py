"""Scores against the truth: metrics, like-for-like comparison with none and the oracle, the
center-view and UV passes, error attribution.
"""
