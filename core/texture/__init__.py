"""Hypertexture as data (paper Sect. 2): noise, DMFs (bias, gain), soft objects, the
texture operations and colour models, chains and their bounds, the sampler, and presets."""
