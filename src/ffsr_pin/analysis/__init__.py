"""Layer 5, analysis: figures of merit, tables and plots computed from results.

``metrics`` and ``tables`` need only the result arrays; ``plots`` imports
matplotlib when it is used. Nothing here runs a simulation.
"""
