"""The study's recomputations that run as parameter sweeps (on ``maglev_sweeps``):

- ``maglev_studies.guideway``: Section 2.5's Figs. 3-17 on the flexible guideway
  (``scripts/guideway_study.py``, docs/guideway.md);
- ``maglev_studies.design_sweeps``: the design toolkit's gain sweeps (Figs. 48-53) through
  the numeric loop beside the LTI ones (``scripts/design.py``, docs/design-toolkit.md).
"""
