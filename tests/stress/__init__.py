"""Stress and bad-input suite: numerical extremes, invariants, hostile arguments, files, memory, the add-on.

Each module attacks one front; all of it runs in plain pytest (`make test`) in
a few minutes on a 2-core machine. What the user sees for each attack is
tabled in README.md ("What we tried and what you see").
"""
