"""The method's command lines: `facedetail reconstruct` and `facedetail synthesize`.
"""
