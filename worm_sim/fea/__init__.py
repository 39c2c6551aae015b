"""Finite elements for the earthworm robot's bellow and cellular structures (no ROS).

Modules: ``beam`` (co-rotational frames and the Newton solver), ``shell`` (axisymmetric thin
shells), ``axisolid`` (axisymmetric Q9 solids), ``cells`` (unit cell and 2x2 structures),
``bellow`` (one bellow), ``verify`` (analytic cases), ``reduce`` (the reduced-model JSON),
``bench`` (cost of accuracy), ``study`` (paper comparison, sensitivities), ``cli``.
See docs/fea.md.
"""
