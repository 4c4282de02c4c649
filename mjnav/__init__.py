"""mjnav: robust mobile-robot navigation research in MuJoCo.

Reference implementation of Zhu et al., "Robust Optimal Navigation Using Nonlinear Model
Predictive Control Method Combined with Recurrent Fuzzy Neural Network" (2018).
Importing the package has no side effects: nothing is plotted, nothing is written.
"""

__version__ = "0.1.0"
