"""Layer 6, simulation: the full free-floating plant and the closed loop around it.

``plant`` (ABA on the manifold, the integrators), ``loop`` (:func:`simulate`, the
sampled-data loop), ``batch`` (many runs stepped together), and the phases of a
run: ``target`` (a free-floating body), ``capture`` and ``events``.
"""
