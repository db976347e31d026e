"""
Validation of the skid model against Tu, Shao, Mechefske (2012) and a skid map.

Modules:

- :mod:`.runs`: the paper's run-ups (Figs. 8-13) and the Harris 1966 sweep (Fig. 7);
- :mod:`.claims`: the paper's qualitative claims as checks with numeric criteria;
- :mod:`.figures`: matplotlib plots, units on every axis;
- :mod:`.sensitivity`: how the skid results move with dt, damping, traction, pocket friction
  and the inner race weight;
- :mod:`.skidmap`: minimum radial load against shaft acceleration, and SKF's rule;
- :mod:`.parallel`: independent points on a process pool, a Dask or a Ray cluster;
- :mod:`.report`: runs everything and writes docs/validation (Markdown, PNG, CSV).

Nothing here imports ROS.
"""
