"""otil: imitation learning from observations with optimal transport.

Implements the modular OT reward framework of "A Deeper Look at Optimal
Transport for Imitation Learning" (Section 3, Table 1): preprocessor, cost,
solver, pseudo-reward, squashing and aggregation, with PWIL, SIL, GWIL,
GDTW-IL and OTIL as presets.
"""

__version__ = "0.1.0"
