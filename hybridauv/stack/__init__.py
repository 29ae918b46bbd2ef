"""stack stage of hybridauv: the onboard control stack (laws + thrust distribution).

- :mod:`.layout`: the packed state and info vectors, named once;
- :mod:`.stack`: :class:`~.stack.ControlStack`, measurement + reference -> commands, for
  any registered law (:mod:`hybridauv.control.laws`).

It comes after ``allocation`` in the stage order: it composes the control laws (stage
``control``) with the thrust distribution (stage ``allocation``).
"""
