"""What a render or bake writes: image and volume formats, PNG, baked voxel grids, OpenVDB."""
