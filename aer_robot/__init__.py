"""aer_robot: the planning core of AER (Neff 2005) for servo robots.

Script, action descriptions, character sketches and animator edits go in; a base
representation (BRep, thesis 7.2) comes out. This package imports neither ``sim`` nor
``hardware``; the command line (``aer_robot.cli``) is the one place that wires them up.
"""

__version__ = "0.1.0"
