"""pytest plugin of tests/tools/mutation_check.py: breaks one public transform of fps_coords
for the whole pytest run (``-p _fps_mutant`` with this folder on PYTHONPATH).

``FPS_MUTATION=<function>:<mutation>``, mutation one of

* ``raise``: raises FPSError before computing anything;
* ``nan``: computes, then returns NaN outputs flagged not ok (the contract kept, the values lost);
* ``swap``: returns the two outputs swapped (flags kept).

The patch replaces the function in its defining module and in every loaded ``fps_coords``
module that imported it by name (``from .focal import field_to_focal``), so the library's own
callers (Instrument.convert, the collision model, the simulator...) get the broken one too.
Not a test module: pytest never collects it (no ``test_`` prefix, outside of collection by name).
"""

import functools
import os
import sys

import numpy as np


def _mutant(fn, mutation):
    from fps_coords.errors import FPSError

    @functools.wraps(fn)
    def broken(*args, **kwargs):
        if mutation == "raise":
            raise FPSError(f"mutation: {fn.__name__} broken")
        out = fn(*args, **kwargs)
        a, b, ok = out[0], out[1], out[2]
        if mutation == "nan":
            a = np.asarray(a, float) * np.nan
            b = np.asarray(b, float) * np.nan
            ok = np.zeros(np.shape(ok), bool)
            a, b, ok = (v[()] if v.ndim == 0 else v for v in (a, b, ok))
        elif mutation == "swap":
            a, b = b, a
        else:
            raise SystemExit(f"unknown mutation {mutation!r}")
        return (a, b, ok) + tuple(out[3:])

    broken.__fps_mutant__ = mutation
    return broken


def _install():
    spec = os.environ.get("FPS_MUTATION")
    if not spec:
        return
    name, mutation = spec.split(":")
    import fps_coords

    original = getattr(fps_coords, name)
    broken = _mutant(original, mutation)
    patched = []
    for modname, mod in list(sys.modules.items()):
        if (modname == "fps_coords" or modname.startswith("fps_coords.")) and getattr(mod, name, None) is original:
            setattr(mod, name, broken)
            patched.append(modname)
    if original.__module__ not in patched:
        raise SystemExit(f"FPS_MUTATION: {name} not patched in its module {original.__module__}")
    sys.stderr.write(f"[mutation] {name}:{mutation} in {', '.join(sorted(patched))}\n")


_install()
