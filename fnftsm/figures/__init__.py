"""The figure layer: every figure fnftsm draws, as a matplotlib figure with its title and caption.

- :mod:`fnftsm.figures.runs`: runs (tracking, error, torque, sliding variable, observer, phase);
- :mod:`fnftsm.figures.studies`: studies, tuning trials and comparisons;
- :mod:`fnftsm.figures.base`: the shared style and helpers (:class:`~fnftsm.figures.base.Chart`,
  :class:`~fnftsm.figures.base.Series`);
- :mod:`fnftsm.figures.analysis`: the numbers drawn (decimated curves, Pareto fronts, trials).

Its users turn the figures into files: the HTML report into inline SVG (:mod:`fnftsm.report`), the
paper's Figures 2-5 (:mod:`fnftsm.paper.figures`) and the tuning outputs into PNG. matplotlib is
imported when a figure is drawn.
"""

from fnftsm.figures.base import Chart, Series, require_matplotlib

__all__ = ["Chart", "Series", "require_matplotlib"]
