"""The formats and their file I/O: the capture and reconstruction folders, EXR, PNG, PLY, the
synthesis outputs, atomic writes.
"""
