"""Example scenarios: :mod:`.driving`, the driver-assistance simulator behind ``pctl-varpomdp demo``."""
