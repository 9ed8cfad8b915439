"""Distance fields of triangle meshes: exact in a band (``voronoi``: the features'
Voronoi regions scan-converted; ``triangles``: point-triangle distances), signed by the
generalized winding number (``winding``), closed parts and topology (``topology``)."""
