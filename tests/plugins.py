"""Throwaway plugins for the extension tests: a texture operation with one parameter, a
preset that uses it, and an analytic clip shape with one parameter a user sets. Both sides
(core's tests and the add-on's, on the installed copy of core) register them from here."""
import numpy as np


def register(core):
    """Register the three into ``core`` (a ``core`` package); returns their names."""
    from importlib import import_module
    plugin = import_module(core.__name__ + ".plugin")
    ops = import_module(core.__name__ + ".texture.operations")
    presets = import_module(core.__name__ + ".texture.presets")
    control = import_module(core.__name__ + ".description.control")
    Param = plugin.Param

    def ripple(st, D, ctx):
        return D * (1.0 - st["depth"] * 0.5 * (1.0 + np.sin(40.0 * ctx.p[:, 2])))

    ops.register(ops.Op("ripple", {"depth": Param(0.5, 0, 1, label="Ripple Depth", soft=(0, 0.8),
                                                  doc="how deep the horizontal ripples cut")},
                        "density", ripple, keeps_zero=True, shared=("depth",)))
    presets.register("rippled", {"chain": [{"op": "ripple", "depth": 0.4}],
                                 "colour": {"model": "solid", "rgb": [0.3, 0.6, 0.9]}, "opacity": 6.0})

    def slab(surface, p):
        return surface["width"] / 2 - np.abs(p[:, 2] - surface["height"])

    control.CLIP_SHAPES.register("slab", control.ClipShape(
        {"height": Param(0.0), "width": Param(0.5, 1e-6, 1e3, label="Slab Width", doc="the slab's thickness")},
        lambda obj, own: {"height": float(np.asarray(obj.matrix)[2, 3]), "width": own["width"]},
        distance=slab, user=("width",), label="Slab", doc="a horizontal slab through the object's origin"))
    return "ripple", "rippled", "slab"


def unregister(core):
    from importlib import import_module
    import_module(core.__name__ + ".description.control").CLIP_SHAPES.unregister("slab")
    import_module(core.__name__ + ".texture.presets").unregister("rippled")
    import_module(core.__name__ + ".texture.operations").unregister("ripple")
