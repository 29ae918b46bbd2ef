"""control stage of hybridauv: the paper's control laws and their configuration.

- :mod:`.laws`: depth-to-pitch guidance (eq. 1), S-plane (eq. 3) with its adaptive offset,
  MSC (eq. 4-6, 17), PID with anti-windup (numba kernels + Python wrappers);
- :mod:`.config`: controller files (TOML, validated on load), ``load_controller``;
- :mod:`.margin`: the eq. 16 stability margin along a run.

The gain procedure that writes the controller files is :mod:`hybridauv.studies.design`
(it needs the plant model). The complete onboard stack (laws + thrust distribution) is
:class:`hybridauv.stack.stack.ControlStack`; see ``docs/control.md``.
"""
