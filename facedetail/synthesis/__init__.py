"""Thesis Chapter 4, synthesising detailed expressions: blend weights (4.1), regions and their
blending (4.2), RBF geometry (4.3), editing within the prototypes' range (4.3.1), retargeting
and motion-capture sequences.
"""
