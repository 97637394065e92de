//! Writing results: atomic files, PNG, ROS map_server PGM/YAML, NumPy .npy.
