"""puzzlebot: design and simulation of jigsaw-docking modular soft robots.

This package is the command line and the orchestration on top of the four
library packages (`models`, `fem`, `optimizer`, `sim_env`); it holds no physics.
"""

__version__ = "0.1.0"
