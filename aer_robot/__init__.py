"""aer_robot: the planning core of AER (Neff 2005) for servo robots.

Script, action descriptions, character sketches and animator edits go in; a base
representation (BRep, thesis 7.2) comes out. This package imports neither ``sim`` nor
``hardware``, its command line (``aer_robot.cli``) included: those layers add their
commands through entry points (ARCHITECTURE.md, "The command line").
"""

__version__ = "0.1.0"
