"""Shapes without FEM: shape spectroscopy (Q_l, W_l) and the Platonic solids."""
