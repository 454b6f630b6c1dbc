"""Files in and out: task TOML and mappings, MoveIt limits, atomic writes, the HDF5 result, result folders,
exports."""
