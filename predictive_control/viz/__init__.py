"""Meshcat replay of closed-loop runs (the paper's stroboscopic Figs. 1, 5 and 6).

* :func:`open_viewer`: start a local meshcat server and print its URL
  (:func:`close_viewer` stops it).
* :func:`replay`: animate a run in that viewer, in real time or slowed down.
* :func:`export_html`: write a self-contained page that plays the run offline.

Robots without visual geometry are drawn with spheres at the joints and cylinders along
the links (:mod:`predictive_control.viz.primitives`).
"""

from .player import close_viewer, export_html, open_viewer, playback_indices, replay
from .primitives import primitive_visual_model, visual_model_for
from .recorder import SceneRecorder
from .scene import ReplayScene, default_strobe_times

__all__ = [
    "ReplayScene",
    "SceneRecorder",
    "close_viewer",
    "default_strobe_times",
    "export_html",
    "open_viewer",
    "playback_indices",
    "primitive_visual_model",
    "replay",
    "visual_model_for",
]
