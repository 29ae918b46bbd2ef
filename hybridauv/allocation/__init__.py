"""allocation stage of hybridauv: switching (eq. 2) and thrust distribution.

- :mod:`.switching`: eps(u), the surface share (smooth, eq. 2, or a hard switch);
- :mod:`.distribution`: demand -> efforts -> commands (weighted pseudo-inverse per group,
  saturation redistributed, residual reported).

The control stack that uses them is the next stage, :mod:`hybridauv.stack`.
"""
