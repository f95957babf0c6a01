"""Pure-numpy reference implementation of sqam's C++ core.

Same names and signatures as the bound C++ (``sqam_tools``); pytest compares the two on every
run. Readable first, fast second.
"""
