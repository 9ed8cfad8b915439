"""The object as a distance field (paper Sect. 3): grids, volume and mesh input, the
distance transforms of volumes (``distance``), the banded field of meshes (``mesh``), the
built-in shapes, and the field a scene needs (``sources``, ``build``, cached by ``cache``)."""
