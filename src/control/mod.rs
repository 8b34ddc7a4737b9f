//! The 1 kHz Cartesian impedance loop.
