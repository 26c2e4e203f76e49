"""Person segmentation (paper 3.1.1): learned likelihood lookup tables and a graph cut per frame.

`tables` learns the tables, `segmenter` solves a frame coarse-to-fine with `energy`, and
`model` reads and writes seg.npz. No file paths except in `model`.
"""
