"""Bundled robots of predictive-control (installed as ``predictive_control.robots``).

Each ``*.urdf`` here is loadable by name: ``load_robot("planar_3dof")``.
"""
