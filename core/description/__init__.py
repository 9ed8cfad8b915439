"""The scene description's parts: its schema (defaults, validation), animation tracks,
and clip surfaces and blending (paper Sect. 4). ``core.scene`` is its public face."""
