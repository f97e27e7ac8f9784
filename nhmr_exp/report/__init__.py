"""Reports: a sweep folder -> L²-norm tables (eq. 29) and figures.

The only package that uses pandas and matplotlib. :mod:`.tables` reads the job folders and writes
the tables and ``report.md``; :mod:`.plots` draws the figures.
"""

from nhmr_exp.report.tables import NotASweep, build_report

__all__ = ["NotASweep", "build_report"]
