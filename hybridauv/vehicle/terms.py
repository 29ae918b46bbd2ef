"""Switches of the plant's force terms (a bit set; the physics tests turn terms off).

Each form module reads :data:`TERM_DAMPING` for its dissipative hull terms and
:data:`TERM_ACTUATORS` for any control terms it holds itself (a coefficient table's terms
with a control angle); the plant reads :data:`TERM_RESTORING` and :data:`TERM_ACTUATORS`.
"""

__all__ = ["TERM_DAMPING", "TERM_RESTORING", "TERM_ACTUATORS", "TERM_ALL"]

TERM_DAMPING = 1
TERM_RESTORING = 2
TERM_ACTUATORS = 4
TERM_ALL = TERM_DAMPING | TERM_RESTORING | TERM_ACTUATORS
