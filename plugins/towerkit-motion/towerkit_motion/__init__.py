"""towerkit-motion: a `motion` detector plugin for towerkit (background subtraction + contours)."""

__version__ = "0.1.0"
