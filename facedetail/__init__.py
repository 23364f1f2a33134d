"""facedetail: the method of Chuang & Lin (2006), *Synthesis of 3D Detailed Facial Expression*.

Reads a capture (never the truth), triangulates markers, recovers normals by shape from shading,
computes normal difference maps and synthesises novel detailed expressions from feature points.
"""

__version__ = "0.1.0"
