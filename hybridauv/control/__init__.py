"""control stage of hybridauv: the paper's control laws and their configuration.

- :mod:`.laws`: the law registry and the controller files' loading (``load_controller``);
  one module per law: :mod:`.laws.msc` (eq. 4-6, 17), :mod:`.laws.splane` (eq. 3 with its
  adaptive offset), :mod:`.laws.pid` (PID with anti-windup);
- :mod:`.shapes`: what the laws share: the S curve (eq. 3, 6), the sliding surface (eq. 5),
  the surge accumulation (eq. 17, i = 1), depth-to-pitch guidance (eq. 1);
- :mod:`.config`: the sections every controller file has, whatever its law;
- :mod:`.margin`: the eq. 16 stability margin along a run.

The gain procedure that writes the controller files is :mod:`hybridauv.studies.design`
(it needs the plant model). The complete onboard stack (laws + thrust distribution) is
:class:`hybridauv.stack.stack.ControlStack`; see ``docs/control.md``.
"""
