"""ofmpc_gen: offset-free MPC design and embedded C generation for magnetic bearings."""
__version__ = "0.1.0"
