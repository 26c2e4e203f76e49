"""Pose reconstruction from regressed pose vectors: decoding, rigid correction, gap filling."""
