"""pecgen: a compiler from a boost converter's FCS-MPC design to fixed-point C for the TI C2000."""
__version__ = "0.1.0"
