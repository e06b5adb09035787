"""Physical and sensor constants: each has its one home here."""

__all__ = ["GRAVITY_MPS2"]

#: Standard gravity, m/s².
GRAVITY_MPS2 = 9.81
