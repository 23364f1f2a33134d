"""Rig and lighting studies: `facedetail sweep`, its parameters and its report.
"""
