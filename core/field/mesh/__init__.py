"""Distance fields of triangle meshes: exact in a band (``voronoi``: the features'
Voronoi regions scan-converted; ``triangles``: point-triangle distances), signed by the
generalized winding number (``winding``), closed parts and topology (``topology``).

Rows of per-face or per-vertex arrays are gathered with ``np.take(a, i, axis=0)``, not
``a[i]``: on a million faces NumPy 1.26's fancy indexing of (n, 3) rows is 2-4x slower.
Reductions over a face's three corners go column by column (``columns``), for the same kind
of reason."""
