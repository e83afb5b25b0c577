"""Tools on top of the library: the benchmark (`bench`) and the brute-force reference it measures against
(`brute_force`). Nothing in the library or the application layer imports them (tests/test_layers.py).
"""
