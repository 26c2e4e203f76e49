"""Cloth simulation: backend-neutral garment arrays, an XPBD solver in Taichi, a numpy reference."""
