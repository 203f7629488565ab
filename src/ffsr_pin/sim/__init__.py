"""Layer 6, simulation: the full free-floating plant and the closed loop around it.

``plant`` (ABA on the manifold, the integrators), ``loop`` (:func:`simulate`, the
sampled-data loop), ``batch`` (many runs stepped together), what both loops share:
``options`` (:class:`~ffsr_pin.sim.options.SimOptions`, the options of a run), ``core``
(timing checks, the guard and its divergence messages, the controller's sampling) and
``record`` (the log and the result), and the phases of a run: ``target`` (a
free-floating body), ``capture`` (capture and release) and ``events``.
"""
