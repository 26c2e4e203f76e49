"""Camera calibration from a checkerboard clip (paper 3.2): detection, view choice, OpenCV."""
