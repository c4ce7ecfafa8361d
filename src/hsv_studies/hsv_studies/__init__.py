"""Studies over runs: comparisons, the paper's reproduction, dispersion campaigns.

* :mod:`hsv_studies.compare`    tables and figures of any number of run bags
* :mod:`hsv_studies.reproduce`  the paper's comparison, written to docs/results.md
"""
