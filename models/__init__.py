"""The exported completion generator(s) and their model cards (installed as o3d_building.models)."""
