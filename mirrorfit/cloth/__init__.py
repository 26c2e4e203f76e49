"""Cloth simulation: backend-neutral garment arrays, an XPBD solver in Taichi, a numpy reference."""

import os

# Taichi prints a banner on import; the library never prints.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")
