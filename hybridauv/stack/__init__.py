"""stack stage of hybridauv: the onboard control stack (laws + thrust distribution).

- :mod:`.laws`: one small kernel per law (MSC, S-plane, PID) over its own gain tuple,
  behind one step interface (:func:`~.laws.law_step_kernel`);
- :mod:`.stack`: :class:`~.stack.ControlStack`, measurement + reference -> commands.

It comes after ``allocation`` in the stage order: it composes the control laws (stage
``control``) with the thrust distribution (stage ``allocation``).
"""
