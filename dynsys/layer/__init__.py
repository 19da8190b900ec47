"""The granular layer itself: N grains on the vibrating plate (issue 19).

The single-ball model of Miao, Sui & Wei (PRE 63, 031304 (2001)) replaces a
layer by one completely inelastic sphere.  This subpackage simulates the layer:

* :mod:`dynsys.layer.records` — :class:`LayerResult`, the engine-neutral record
  of a layer run (the 1-D column here, a 3-D LAMMPS layer elsewhere).

Layer order: above ``physics``, below ``explore`` (``tests/test_layers.py``).
"""
